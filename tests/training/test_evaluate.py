"""`uav-spline evaluate`: the deterministic policy on scenarios, its output and its refusals."""

import json
import shutil

from agents.learned import DEFAULT_POLICY_DIR, DEFAULT_REFINE_POLICY_DIR
from training.cli import main


def _policy_copy(tmp_path, name="pol"):
    folder = tmp_path / name
    shutil.copytree(DEFAULT_POLICY_DIR, folder)
    return folder


def test_evaluate_command_is_deterministic(capsys):
    args = ["evaluate", "--model", str(DEFAULT_POLICY_DIR), "--n", "3"]
    assert main(args) == 0
    first = capsys.readouterr().out
    assert main(args) == 0
    second = capsys.readouterr().out

    def strip_time(text):
        return [line.rsplit(None, 1)[0] for line in text.splitlines()[1:-1]]

    assert strip_time(first) == strip_time(second)
    assert "paper-like-9000" in first


def test_evaluate_command_rolls_out_a_refine_env_policy(capsys):
    args = ["evaluate", "--model", str(DEFAULT_REFINE_POLICY_DIR), "--n", "2"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "paper-like-9001" in out and "2 scenarios: median J/chord" in out
    assert main([*args, "--samples", "4"]) == 2
    assert "--samples" in capsys.readouterr().err


def test_policy_folder_problems_are_refused_naming_the_file(tmp_path, capsys):
    cases = {}
    folder = _policy_copy(tmp_path, "no_stats")
    (folder / "vecnormalize.pkl").unlink()
    cases[folder] = "vecnormalize.pkl: missing"
    folder = _policy_copy(tmp_path, "no_config")
    (folder / "config.json").unlink()
    cases[folder] = "config.json: missing"
    for name in ("config.json", "model.zip", "vecnormalize.pkl"):
        folder = _policy_copy(tmp_path, f"bad_{name}")
        (folder / name).write_text("{trunc")
        cases[folder] = f"{name}: cannot"
    for folder, message in cases.items():
        assert main(["evaluate", "--model", str(folder), "--n", "1"]) == 2, folder
        err = capsys.readouterr().err
        assert message in err and len(err.splitlines()) == 1, err
    # The policy's cost preset is the one it is scored under.
    folder = _policy_copy(tmp_path, "surveillance")
    cfg = json.loads((folder / "config.json").read_text())
    cfg["hyperparams"]["env_kwargs"]["cost"] = "surveillance"
    (folder / "config.json").write_text(json.dumps(cfg))
    rows = {}
    for model in (DEFAULT_POLICY_DIR, folder):
        assert main(["evaluate", "--model", str(model), "--n", "1"]) == 0
        rows[model] = capsys.readouterr().out.splitlines()[1].split()[1:3]  # J, J chord
    assert rows[folder] != rows[DEFAULT_POLICY_DIR]


def test_evaluate_names_its_rows_as_compare_does_and_refuses_typos(tmp_path, capsys):
    csv_path = tmp_path / "rows.csv"
    assert main(["evaluate", "--model", str(DEFAULT_POLICY_DIR), "--n", "1", "--csv",
                 str(csv_path)]) == 0
    assert "ppo-greedy" in csv_path.read_text()  # the mean action, as compare calls it
    capsys.readouterr()
    enclosed = tmp_path / "enclosed.json"
    walls = [([360, 360, -10], [370, 440, 110]), ([430, 360, -10], [440, 440, 110]),
             ([360, 360, -10], [440, 370, 110]), ([360, 430, -10], [440, 440, 110])]
    enclosed.write_text(json.dumps({
        "bounds": [[0, 500], [0, 500], [0, 100]], "start": [20, 20, 50], "goal": [400, 400, 50],
        "obstacles": [{"type": "box", "min": lo, "max": hi} for lo, hi in walls]}))
    for args, needle in (
        (["--scenarios", "tset"], "is not a split (train, test, train-mixed), a suite"),
        (["--model", str(tmp_path / "nothere")], "does not exist"),
        (["--samples", "5000"], "--samples in [1, 4096]"),
        (["--csv", "/proc/rows.csv"], "--csv: cannot create /proc/rows.csv"),
        (["--scenarios", str(enclosed)], f"{enclosed}: enclosed: no collision-free path"),
    ):
        full = ["evaluate", "--model", str(DEFAULT_POLICY_DIR), *args]
        assert main(full) == 2
        err = capsys.readouterr().err.strip()
        assert needle in err and len(err.splitlines()) == 1, err

"""`uav-spline smooth` and `uav-spline scenario`: outputs, exit codes and messages."""

import json

import numpy as np
import pytest
from scipy.interpolate import BSpline

from training.cli import main
from uav_spline_env.io import load_scenario, save_scenario, scenario_to_dict
from uav_spline_env.scenarios import paper_like


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("sc") / "p.json"
    save_scenario(paper_like(4), path)
    return path


@pytest.mark.parametrize("method", ["polyline", "uniform", "chord", "fitpack"])
def test_smooth_writes_a_solution_that_scipy_reproduces(scenario_file, tmp_path, method, capsys):
    out = tmp_path / "sol.json"
    assert main(["smooth", str(scenario_file), "--method", method, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "collision_free=" in text and "J =" in text
    sol = json.loads(out.read_text())
    assert sol["method"] == method and sol["scenario"] == "paper-like-04"
    spline = BSpline(np.array(sol["knots"]), np.array(sol["control_points"]), sol["degree"])
    sc = load_scenario(scenario_file)
    X = spline(np.linspace(0, 1, 20001))
    np.testing.assert_allclose(X[0], sc.start, atol=1e-9)
    np.testing.assert_allclose(X[-1], sc.goal, atol=1e-9)
    L = np.linalg.norm(np.diff(X, axis=0), axis=1).sum()
    assert sol["metrics"]["length_m"] == pytest.approx(L, rel=1e-3)
    clearance = sc.signed_distance(X).min()
    assert abs(sol["metrics"]["min_clearance_m"] - clearance) < 0.5
    assert sol["metrics"]["collision_free"] == bool(sol["metrics"]["min_clearance_m"] >= sc.buffer)
    assert set(sol["cost"]["terms"]) == {
        "data",
        "curvature",
        "dynamics",
        "length",
        "knots",
        "obstacle",
    }


def test_a_start_exactly_on_the_buffer_is_planned_and_smoothed(tmp_path, capsys):
    # The loader takes clearance == buffer; the planner used to refuse it (exit 2), and a
    # start a millimetre outside it ended in "no collision-free path".
    d = {"name": "rooftop", "bounds": [[0, 2000], [0, 2000], [0, 500]],
         "start": [500, 500, 305], "goal": [1800, 1600, 50], "buffer": 5,
         "obstacles": [{"type": "box", "min": [400, 400, 0], "max": [600, 600, 300]},
                       {"type": "cylinder", "center": [1200, 1100], "radius": 100,
                        "z": [0, 450]}]}
    path = tmp_path / "rooftop.json"
    path.write_text(json.dumps(d))
    out = tmp_path / "sol.json"
    assert main(["smooth", str(path), "--method", "polyline", "--out", str(out)]) == 0
    sol = json.loads(out.read_text())
    assert sol["metrics"]["collision_free"]
    assert sol["metrics"]["min_clearance_m"] == pytest.approx(5.0, abs=1e-9)


def test_bad_box_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys):
    d = scenario_to_dict(paper_like(1))
    d["obstacles"].append({"type": "box", "min": [500, 500, 0], "max": [400, 600, 100]})
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(d))
    out = tmp_path / "sol.json"
    assert main(["smooth", str(bad), "--method", "chord", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "bad.json" in err and "obstacles[" in err and "max" in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["smooth", "missing.json", "--method", "chord", "--out", "x.json"], "missing.json"),
        (["smooth", "{sc}", "--method", "nope", "--out", "x.json"], "unknown method"),
        (["smooth", "{sc}", "--n-control", "3", "--method", "chord", "--out", "x.json"],
         "--n-control: n_control"),
        (["smooth", "{sc}", "--method", "ppo", "--n-control", "20", "--out", "x.json"],
         "ppo was trained for 14 control points, got 20"),
        (["smooth", "{sc}", "--preset", "fast", "--method", "chord", "--out", "x.json"],
         "--preset: unknown"),
        (["smooth", "{sc}", "--method", "chord", "--out", "{sc}/x.json"], "is a file"),
        (["smooth", "{sc}", "--method", "chord", "--out", "."],
         "--out: . exists and is not a file"),
    ],
)
def test_user_errors_exit_2(args, needle, scenario_file, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = [a.format(sc=scenario_file) for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err
    assert not (tmp_path / "x.json").exists()


def test_an_unavailable_method_exits_2(scenario_file, tmp_path, capsys, monkeypatch):
    from agents import registry

    monkeypatch.setitem(registry.METHODS, "ghost", "agents.no_such_module:Ghost")
    out = tmp_path / "x.json"
    assert main(["smooth", str(scenario_file), "--method", "ghost", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "'ghost' is unavailable" in err
    assert not out.exists()


def test_scenario_suite_files_round_trip(tmp_path, capsys):
    assert main(["scenario", "--suite", "paper5", "--out", str(tmp_path)]) == 0
    files = sorted(tmp_path.glob("*.json"))
    assert [f.stem for f in files] == [f"paper-like-0{i}" for i in range(1, 6)]
    assert load_scenario(files[0]) == paper_like(1)
    capsys.readouterr()
    assert main(["scenario", "--suite", "nope", "--out", str(tmp_path / "n")]) == 2
    assert "--suite: unknown name 'nope'" in capsys.readouterr().err
    assert not (tmp_path / "n").exists()
    assert main(["scenario", "--suite", "paper5", "--out", "/proc/nope"]) == 2


def test_negative_seed_is_an_argparse_error(scenario_file, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["smooth", str(scenario_file), "--method", "chord", "--seed", "-1", "--out",
              str(tmp_path / "x.json")])
    assert exit_info.value.code == 2
    assert "--seed: must be >= 0" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def test_scenario_out_must_be_a_folder(tmp_path, capsys):
    target = tmp_path / "afile"
    target.write_text("")
    assert main(["scenario", "--suite", "paper5", "--out", str(target)]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err


def test_ctrl_c_before_a_command_starts_is_one_line_and_130(monkeypatch, capsys):
    # Building the parser imports numpy, scipy and torch: seconds in which Ctrl-C can land.
    import training.cli

    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(training.cli, "build_parser", interrupted)
    try:
        code = main(["compare"])
    except KeyboardInterrupt:  # escaping, it would stop the whole test session
        pytest.fail("Ctrl-C before the command escaped main()")
    assert code == 130 and capsys.readouterr().err == "uav-spline: interrupted\n"


def test_a_line_break_in_a_file_name_stays_on_the_error_line(tmp_path, capsys):
    folder = tmp_path / "odd"
    folder.mkdir()
    (folder / "a\nb.json").write_text('{"buffer": -1}')
    assert main(["compare", "--scenarios", str(folder), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "a\\nb.json" in err

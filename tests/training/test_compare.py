"""`uav-spline compare`: outputs, resuming, bad input, the Table-2 summary."""

import csv
import dataclasses
import json

import numpy as np
import pytest
from scipy import stats

from agents import registry
from training import compare
from training.cli import main
from training.report import COLUMNS, _mean_ci, format_markdown, read_rows
from uav_spline_env.cost import TERMS
from uav_spline_env.io import save_scenario
from uav_spline_env.scenarios import wall_gap
from uav_spline_env.solution import read_solution
from uav_spline_env.world import Box

CHEAP = "uniform,chord"


@pytest.fixture(scope="module")
def scenario_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("scenarios")
    save_scenario(wall_gap(), d / "wall-gap.json")
    return d


def _compare(scenario_dir, out, methods=CHEAP, *extra):
    return main(["compare", "--scenarios", str(scenario_dir), "--methods", methods,
                 "--seeds", "1", "--out", str(out), "--workers", "1", "--no-figures", *extra])


def _csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_compare_writes_rows_and_solutions_then_resumes(scenario_dir, tmp_path, monkeypatch,
                                                        capsys):
    out = tmp_path / "run"
    assert _compare(scenario_dir, out) == 0
    printed = capsys.readouterr().out
    assert "| uniform |" in printed and "| chord |" in printed
    rows = _csv(out / "results.csv")
    assert [(r["scenario"], r["method"], r["seed"]) for r in rows] == [
        ("wall-gap", "uniform", "0"), ("wall-gap", "chord", "0")]
    assert list(rows[0]) == list(COLUMNS)
    assert {f"cost_{t}" for t in TERMS} <= set(rows[0])
    for r in rows:
        sol = json.loads((out / "solutions" / f"wall-gap__{r['method']}__seed0.json").read_text())
        assert float(r["cost_total"]) == sol["cost"]["total"]
        assert float(r["length_m"]) == sol["metrics"]["length_m"]
        assert (r["collision_free"] == "True") == sol["metrics"]["collision_free"]
    assert "Collision-free" in (out / "results.md").read_text()
    before = (out / "results.csv").read_text()

    # Second run: nothing is recomputed.
    def boom(task):
        raise AssertionError(f"recomputed {task.method}")

    monkeypatch.setattr(compare, "solve_task", boom)
    assert _compare(scenario_dir, out) == 0
    assert (out / "results.csv").read_text() == before
    assert "2 reused" in capsys.readouterr().out

    # A lost solution file (an interrupted run) is redone, and only that one.
    monkeypatch.undo()
    done = []
    original = compare.solve_task
    monkeypatch.setattr(compare, "solve_task", lambda t: done.append(t.method) or original(t))
    (out / "solutions" / "wall-gap__chord__seed0.json").unlink()
    assert _compare(scenario_dir, out) == 0
    assert done == ["chord"]
    assert len(_csv(out / "results.csv")) == 2

    # A damaged solution file is redone too (with the figures, which read every file).
    done.clear()
    (out / "solutions" / "wall-gap__uniform__seed0.json").write_text("{trunc")
    assert main(["compare", "--scenarios", str(scenario_dir), "--methods", CHEAP, "--out",
                 str(out), "--workers", "1"]) == 0
    assert done == ["uniform"]
    read_solution(out / "solutions" / "wall-gap__uniform__seed0.json")
    # So is one whose digest still matches but whose figures do not parse.
    done.clear()
    path = out / "solutions" / "wall-gap__chord__seed0.json"
    data = json.loads(path.read_text())
    data["metrics"]["length_m"] = "abc"
    path.write_text(json.dumps(data))
    (out / "results.csv").unlink()
    assert main(["compare", "--scenarios", str(scenario_dir), "--methods", CHEAP, "--out",
                 str(out), "--workers", "1"]) == 0
    assert done == ["chord"] and len(_csv(out / "results.csv")) == 2
    # And one that parses but says other than its curve does (a hand-edited J or curve).
    for edit in (lambda d: d["cost"].update(total=-1.0),
                 lambda d: d["control_points"][3].__setitem__(2, 0.0)):
        done.clear()
        data = json.loads(path.read_text())
        edit(data)
        path.write_text(json.dumps(data))
        assert _compare(scenario_dir, out) == 0
        assert done == ["chord"]
    assert float(next(r for r in _csv(out / "results.csv")
                      if r["method"] == "chord")["cost_total"]) > 0

    # Outputs are readable like any file the user writes (not mkstemp's 0600).
    for name in ("results.csv", "results.md", "solutions/wall-gap__chord__seed0.json"):
        assert (out / name).stat().st_mode & 0o044 == 0o044, name


def test_compare_redoes_runs_whose_scenario_changed(tmp_path, monkeypatch):
    scenarios = tmp_path / "scen"
    save_scenario(wall_gap(), scenarios / "wall-gap.json")
    out = tmp_path / "run"
    assert _compare(scenarios, out) == 0
    before = {r["method"]: r["cost_total"] for r in _csv(out / "results.csv")}
    # Same name, new content: a bigger buffer. Reusing the old files would be wrong.
    save_scenario(dataclasses.replace(wall_gap(), buffer=8.0), scenarios / "wall-gap.json")
    done = []
    original = compare.solve_task
    monkeypatch.setattr(compare, "solve_task", lambda t: done.append(t.method) or original(t))
    assert _compare(scenarios, out) == 0
    assert sorted(done) == ["chord", "uniform"]
    after = {r["method"]: r["cost_total"] for r in _csv(out / "results.csv")}
    assert after.keys() == before.keys() and all(after[m] != before[m] for m in before)
    done.clear()
    assert _compare(scenarios, out) == 0 and done == []  # and now it is reused


def test_scenario_names_that_differ_only_in_odd_characters_keep_apart(tmp_path):
    scenarios = tmp_path / "scen"
    long_name = "w" * 300
    for i, name in enumerate(["a b", "a_b", long_name, ".hidden"]):
        save_scenario(dataclasses.replace(wall_gap(), name=name), scenarios / f"s{i}.json")
    out = tmp_path / "run"
    assert _compare(scenarios, out, "chord") == 0
    files = sorted((out / "solutions").glob("*.json"))
    assert len(files) == 4 and all(len(f.name) < 120 for f in files)  # none hidden
    assert {read_solution(f).scenario for f in files} == {"a b", "a_b", long_name, ".hidden"}


def test_compare_in_worker_processes_with_figures(scenario_dir, tmp_path):
    out = tmp_path / "par"
    code = main(["compare", "--scenarios", str(scenario_dir), "--methods", "polyline,chord",
                 "--seeds", "2", "--out", str(out), "--workers", "2"])
    assert code == 0
    # The rows in the tasks' order (scenario, method, seed), whichever worker finished first.
    assert list(read_rows(out / "results.csv")) == [
        ("wall-gap", m, seed) for m in ("polyline", "chord") for seed in (0, 1)]
    assert len(list((out / "solutions").glob("*.json"))) == 4
    figs = {p.name for p in (out / "figures").glob("*.png")}
    assert {"wall-gap__paths.png", "wall-gap__curvature.png"} <= figs


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--methods", "chord,nope"], "unknown method 'nope'"),
        (["--methods", " , "], "no method"),
        (["--scenarios", "/no/such/dir"], "not a folder, a scenario file or a suite"),
        (["--scenarios", ""], "--scenarios: empty"),
        (["--scenarios", "paper5", "--methods", "chord", "--out", "/proc/no-such-folder"],
         "--out: cannot create /proc/no-such-folder"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, args, needle):
    assert main(["compare", "--out", str(tmp_path / "o"), "--no-figures", *args]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o" / "results.csv").exists()


def test_bad_scenario_file_exits_2_naming_it(tmp_path, capsys):
    d = tmp_path / "sc"
    d.mkdir()
    (d / "broken.json").write_text('{"bounds": [[0, 1]], "start": [0, 0, 0], "goal": [1, 1, 1]}')
    assert _compare(d, tmp_path / "o") == 2
    err = capsys.readouterr().err.strip()
    assert "broken.json" in err and len(err.splitlines()) == 1
    empty = tmp_path / "empty"
    empty.mkdir()
    assert _compare(empty, tmp_path / "o") == 2
    assert "no *.json" in capsys.readouterr().err


def test_unplannable_scenario_exits_2_naming_it_and_writes_nothing(tmp_path, capsys):
    d = tmp_path / "sc"
    d.mkdir()
    wall = Box(min=(1000.0, 0.0, 0.0), max=(1050.0, 2000.0, 500.0))  # no way around
    save_scenario(dataclasses.replace(wall_gap(), name="sealed", obstacles=(wall,)),
                  d / "sealed.json")
    assert _compare(d, tmp_path / "o") == 2
    err = capsys.readouterr().err.strip()
    assert "sealed: no collision-free path" in err and len(err.splitlines()) == 1
    assert str(d / "sealed.json") in err  # the file, not just the scenario's name
    assert not (tmp_path / "o").exists()


def test_out_below_a_file_exits_2(scenario_dir, tmp_path, capsys):
    (tmp_path / "afile").write_text("")
    assert _compare(scenario_dir, tmp_path / "afile" / "run") == 2
    assert "afile is a file" in capsys.readouterr().err


@pytest.mark.parametrize("name, make, needle", [
    ("results.csv", "folder", "results.csv exists and is not a file"),
    ("results.md", "folder", "results.md exists and is not a file"),
    ("solutions", "file", "solutions exists and is not a folder"),
    ("figures", "file", "figures exists and is not a folder"),
])
def test_an_out_folder_that_cannot_take_the_results_exits_2_before_any_run(
        scenario_dir, tmp_path, capsys, name, make, needle):
    out = tmp_path / "run"
    out.mkdir()
    (out / name).mkdir() if make == "folder" else (out / name).write_text("")
    assert _compare(scenario_dir, out) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.splitlines()) == 1
    assert sorted(p.name for p in out.iterdir()) == [name]  # no run was made


@pytest.mark.parametrize("damage", [b"\xff\xfe\x00garbage\n", b"a," + b"x" * 200_000 + b"\n"],
                         ids=["undecodable", "oversized"])
def test_a_damaged_results_csv_is_rebuilt(scenario_dir, tmp_path, damage):
    out = tmp_path / "run"
    assert _compare(scenario_dir, out) == 0
    expected = _csv(out / "results.csv")
    (out / "results.csv").write_bytes(damage)
    # The rows come back from the solution files (the results' ground truth).
    assert _compare(scenario_dir, out) == 0
    assert _csv(out / "results.csv") == expected


def test_names_the_font_lacks_give_no_warnings_in_the_figures(tmp_path, recwarn):
    folder = tmp_path / "names"
    folder.mkdir()
    save_scenario(dataclasses.replace(wall_gap(), name="drone \U0001F681 path"),
                  folder / "x.json")
    assert main(["compare", "--scenarios", str(folder), "--methods", "chord", "--workers", "1",
                 "--out", str(tmp_path / "o")]) == 0
    assert list((tmp_path / "o" / "figures").glob("*paths.png"))
    assert not [w for w in recwarn if "Glyph" in str(w.message)]


def test_a_damaged_row_costs_only_itself(scenario_dir, tmp_path):
    out = tmp_path / "run"
    assert _compare(scenario_dir, out, "polyline,uniform,chord") == 0
    lines = (out / "results.csv").read_bytes().splitlines(keepends=True)
    assert len(lines) == 4  # the header and a row per method
    bad = lines[2].replace(b"uniform", b"unif\xffrm")  # an undecodable name: no run has it
    huge = b"x," * 3 + b"y" * 200_000 + b"\n"  # over the csv module's field limit
    (out / "results.csv").write_bytes(lines[0] + huge + bad + lines[1] + lines[3])
    # A run of one method keeps the rows of the others (their files are not re-read).
    assert _compare(scenario_dir, out, "chord") == 0
    assert sorted(r["method"] for r in _csv(out / "results.csv")) == ["chord", "polyline"]


def test_unregistered_methods_are_left_out_of_the_default_list(monkeypatch, caplog):
    monkeypatch.setitem(registry.METHODS, "ghost", "agents.no_such_module:Ghost")
    methods = compare.resolve_methods(None)
    assert "ghost" not in methods and "chord" in methods
    assert "leaving out method 'ghost'" in caplog.text
    with pytest.raises(compare.InputError, match="unavailable"):
        compare.resolve_methods("chord,ghost")


def test_summary_interval_and_change_vs_chord():
    x = [1.0, 2.0, 4.0]
    mean, half = _mean_ci(x)
    lo, hi = stats.t.interval(0.95, 2, loc=np.mean(x), scale=stats.sem(x))
    assert mean == pytest.approx(np.mean(x)) and half == pytest.approx((hi - lo) / 2)
    base = {c: 1.0 for c in COLUMNS if c not in ("scenario", "method", "seed")}
    rows = [dict(base, scenario="s", method="chord", seed=0, length_m=100.0, cost_total=10.0,
                 collision_free=False),
            dict(base, scenario="s", method="ga+refine", seed=0, length_m=90.0, cost_total=2.0,
                 collision_free=True)]
    text = format_markdown(rows, ["chord", "ga+refine"], ["s"], 1)
    line = next(s for s in text.splitlines() if s.startswith("| ga+refine |"))
    assert "-10.0 %" in line and "-80.0 %" in line and "100 %" in line
    assert "10.000*" in text


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_compare_on_a_scenario_without_obstacles(tmp_path):
    d = tmp_path / "scenarios"
    d.mkdir()
    empty = dataclasses.replace(wall_gap(), name="empty", obstacles=())
    save_scenario(empty, d / "empty.json")
    out = tmp_path / "run"
    assert _compare(d, out, CHEAP, "--seeds", "2") == 0
    rows = _csv(out / "results.csv")
    assert len(rows) == 4
    assert all(float(r["min_clearance_m"]) == np.inf and r["collision_free"] == "True"
               for r in rows)
    path = out / "solutions" / "empty__chord__seed0.json"
    assert read_solution(path).evaluation.metrics.min_clearance_m == np.inf
    # Strict JSON (no Infinity): the clearance to no obstacle is null.
    strict = json.loads(path.read_text(), parse_constant=lambda name: pytest.fail(name))
    assert strict["metrics"]["min_clearance_m"] is None


def test_finished_runs_missing_from_the_csv_are_recovered(scenario_dir, tmp_path, monkeypatch):
    out = tmp_path / "run"
    assert _compare(scenario_dir, out) == 0
    full = (out / "results.csv").read_text()
    lines = full.splitlines(keepends=True)
    (out / "results.csv").write_text("".join(lines[:-1]))  # the last run's row lost

    def boom(task):
        raise AssertionError(f"recomputed {task.method}")

    monkeypatch.setattr(compare, "solve_task", boom)
    assert _compare(scenario_dir, out) == 0
    assert (out / "results.csv").read_text() == full


def test_interrupted_sweep_stops_at_once_and_resumes(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "training.cli", "compare", "--scenarios", "default",
           "--methods", "chord,ga", "--workers", "2", "--no-figures",
           "--out", str(out)]
    # Default SIGINT in the child: a test run started in the background by a shell without
    # job control inherits SIGINT ignored (and Python then installs no handler), as nohup does.
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.monotonic()
    while not list(out.glob("solutions/*.json")) and time.monotonic() < t0 + 120:
        time.sleep(0.05)
    seen, t1 = len(list(out.glob("solutions/*.json"))), time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C in a terminal: the whole process group
    stdout, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, (
        f"first solution after {t1 - t0:.2f} s ({seen} seen), exit after "
        f"{time.monotonic() - t1:.2f} s with {len(list(out.glob('solutions/*.json')))}; "
        f"stderr {err!r}; stdout {stdout[-400:]!r}"
    )
    assert err.strip().splitlines()[-1] == "uav-spline compare: interrupted"
    assert "Traceback" not in err
    done = {p.name for p in out.glob("solutions/*.json")}
    assert 1 <= len(done) < 16 and not list(out.rglob(".*.tmp"))
    rows = _csv(out / "results.csv")
    assert {f"{r['scenario']}__{r['method']}__seed0.json" for r in rows} == done

    result = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    assert f"16 solution files ({len(done)} reused)" in result.stdout

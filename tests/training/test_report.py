"""results.csv rows and the Table-2-style summary: round trips and scipy's t-interval."""

import math

import numpy as np
import pytest
from scipy import stats

from training.report import (
    COLUMNS,
    format_markdown,
    read_rows,
    row_from_solution,
    row_key,
    summarize,
    write_rows,
)
from uav_spline_env.bspline import Spline
from uav_spline_env.cost import TERMS
from uav_spline_env.evaluation import Evaluation
from uav_spline_env.metrics import Metrics
from uav_spline_env.solution import Solution


def _solution(seed=4, **metrics) -> Solution:
    m = dict(length_m=2801.5, max_curvature_per_m=0.0123, straightness_ratio=1.0401,
             min_clearance_m=5.25, collision_free=True, max_speed_mps=11.5,
             max_accel_mps2=0.75, inside_bounds=True)
    m.update(metrics)
    terms = {t: 0.1 * (i + 1) for i, t in enumerate(TERMS)}
    return Solution(
        scenario="paper-like-01", method="ga+refine",
        spline=Spline([0, 0, 1, 1], [[0, 0, 20], [2000, 1800, 200]], 1),
        evaluation=Evaluation(total=3.75, terms=terms, metrics=Metrics(**m)),
        compute_time_s=0.697, evaluations=6400, seed=seed,
    )


def _row(method="chord", scenario="s", seed=0, **values) -> dict[str, object]:
    row = dict(row_from_solution(_solution(seed)), method=method, scenario=scenario)
    row.update(values)
    return row


def test_row_of_a_solution_has_every_column_typed():
    sol = _solution(collision_free=False, min_clearance_m=-1.5)
    row = row_from_solution(sol)
    assert tuple(row) == COLUMNS
    assert (row["scenario"], row["method"], row["seed"]) == ("paper-like-01", "ga+refine", 4)
    assert row["collision_free"] is False and row["inside_bounds"] is True
    assert row["min_clearance_m"] == -1.5 and row["length_m"] == 2801.5
    assert row["compute_time_s"] == 0.697 and row["evaluations"] == 6400
    assert row["cost_total"] == 3.75
    assert [row[f"cost_{t}"] for t in TERMS] == [sol.evaluation.terms[t] for t in TERMS]
    assert row_key(row) == ("paper-like-01", "ga+refine", 4)
    assert row_from_solution(_solution(seed=None))["seed"] == 0


def test_rows_round_trip_through_the_csv(tmp_path):
    rows = [_row(seed=0, length_m=1 / 3, min_clearance_m=math.inf),
            _row(method="ga", seed=1, collision_free=False, cost_total=1e-17),
            _row(method="ga", scenario="t", seed=2, max_curvature_per_m=0.1 + 0.2)]
    path = tmp_path / "out" / "results.csv"
    path.parent.mkdir()
    write_rows(path, rows)
    back = read_rows(path)
    assert list(back) == [row_key(r) for r in rows]
    for r in rows:
        got = back[row_key(r)]
        assert got == r
        assert all(type(got[c]) is type(r[c]) for c in COLUMNS)
    assert [p.name for p in path.parent.iterdir()] == ["results.csv"]  # no temporary left


def test_numpy_values_round_trip_through_the_csv(tmp_path):
    row = _row(length_m=np.float64(2.5), collision_free=np.True_, evaluations=np.int64(3))
    write_rows(tmp_path / "r.csv", [row])
    assert read_rows(tmp_path / "r.csv")[row_key(row)]["length_m"] == 2.5


def test_reading_skips_damaged_rows_and_a_missing_file(tmp_path):
    assert read_rows(tmp_path / "none.csv") == {}
    good = [_row(seed=0), _row(seed=1), _row(seed=2)]
    path = tmp_path / "results.csv"
    write_rows(path, good)
    lines = path.read_text().splitlines()
    lines[2] = lines[2].replace(",1,", ",one,", 1)  # seed 1 does not parse
    lines[3] = lines[3].rsplit(",", 1)[0]  # seed 2 lacks its last column
    path.write_text("\n".join([*lines, "s,chord,7,2.0"]) + "\n")  # and a truncated row
    assert list(read_rows(path)) == [("s", "chord", 0)]
    path.write_text(",".join(c for c in COLUMNS if c != "cost_total") + "\n")
    assert read_rows(path) == {}


def test_only_undecodable_names_cost_their_rows(tmp_path):
    path = tmp_path / "results.csv"
    # A name may hold U+FFFD itself; only bytes that are no UTF-8 mark a damaged row.
    write_rows(path, [_row(scenario="gap \ufffd one"), _row(scenario="bad", seed=1)])
    path.write_bytes(path.read_bytes().replace(b"bad", b"b\xffd"))
    assert list(read_rows(path)) == [("gap \ufffd one", "chord", 0)]


def test_rows_are_rewritten_only_when_they_changed(tmp_path):
    path = tmp_path / "results.csv"
    write_rows(path, [_row()])
    path.chmod(0o444)
    before = path.stat()
    write_rows(path, [_row()], if_changed=True)  # the same text: the file is left alone
    after = path.stat()
    assert (after.st_mtime_ns, after.st_mode, after.st_ino) == (
        before.st_mtime_ns, before.st_mode, before.st_ino)
    write_rows(path, [_row(seed=1)], if_changed=True)
    assert list(read_rows(path)) == [("s", "chord", 1)]


def test_names_with_csv_and_markdown_specials_round_trip_exactly(tmp_path):
    # The markdown table's cell escaping once reached the CSV too: every run added a row.
    names = ["wall | gap  two", "line1\nline2", " pad ", "tab\tx", 'quo"te, comma', "\U0001F681"]
    rows = [_row(scenario=n, seed=i) for i, n in enumerate(names)]
    write_rows(tmp_path / "r.csv", rows)
    assert [k[0] for k in read_rows(tmp_path / "r.csv")] == names


def test_a_later_row_with_the_same_key_wins(tmp_path):
    write_rows(tmp_path / "r.csv", [_row(cost_total=5.0), _row(cost_total=2.0)])
    (row,) = read_rows(tmp_path / "r.csv").values()
    assert row["cost_total"] == 2.0


def test_rows_can_carry_extra_columns(tmp_path):
    path = tmp_path / "r.csv"
    write_rows(path, [dict(_row(), chord_cost_total=9.5)], columns=[*COLUMNS, "chord_cost_total"])
    assert path.read_text().splitlines()[0].split(",")[-1] == "chord_cost_total"
    assert path.read_text().splitlines()[1].endswith(",9.5")
    assert read_rows(path)[("s", "chord", 0)]["cost_total"] == 3.75


def test_summary_means_intervals_and_rates():
    lengths = [100.0, 104.0, 109.0, 101.0]
    rows = [_row("ga", seed=i, length_m=v, collision_free=i != 1) for i, v in enumerate(lengths)]
    rows += [_row("chord", cost_total=7.0), _row("cmaes", min_clearance_m=math.inf, seed=1),
             _row("cmaes", min_clearance_m=math.inf, seed=2)]
    summaries = summarize(rows, ["ga", "random", "chord", "cmaes"])
    assert [s.method for s in summaries] == ["ga", "chord", "cmaes"]  # no rows: left out
    ga, chord, cmaes = summaries
    assert ga.n == 4 and ga.collision_free_rate == 0.75
    lo, hi = stats.t.interval(0.95, 3, loc=np.mean(lengths), scale=stats.sem(lengths))
    assert ga.mean["length_m"] == pytest.approx(np.mean(lengths))
    assert ga.half_width["length_m"] == pytest.approx((hi - lo) / 2)
    assert ga.half_width["cost_total"] == 0.0  # equal values
    assert set(ga.mean) == set(COLUMNS) - {"scenario", "method", "seed", "collision_free",
                                           "inside_bounds"}
    assert chord.n == 1 and chord.mean["cost_total"] == 7.0
    assert math.isnan(chord.half_width["cost_total"])  # no interval from one value
    assert cmaes.mean["min_clearance_m"] == math.inf
    assert math.isnan(cmaes.half_width["min_clearance_m"])


def test_markdown_without_chord_has_no_change_columns():
    rows = [_row("ga", "a", 0, length_m=100.0, cost_total=2.0),
            _row("ga", "a", 1, length_m=110.0, cost_total=4.0, collision_free=False,
                 inside_bounds=False),
            _row("random", "b|c\nd", 0, length_m=120.0, cost_total=1.25)]
    text = format_markdown(rows, ["ga", "random", "ppo"], ["a", "b|c\nd"], 2)
    assert text.endswith("\n") and "Δ" not in text and "vs chord" not in text
    assert "2 scenarios x 2 seed(s)" in text and "inside the airspace." in text
    lines = text.splitlines()
    header = next(s for s in lines if s.startswith("| Method |"))
    assert header.split(" | ")[2:7] == ["Path length (m)", "Max curvature (1/m)",
                                        "Compute time (s)", "Straightness ratio", "J"]
    half = stats.t.ppf(0.975, 1) * np.std([100.0, 110.0], ddof=1) / math.sqrt(2)
    ga = next(s for s in lines if s.startswith("| ga |"))
    assert ga.startswith(f"| ga | 2 | 105.0 ± {half:.1f} |") and ga.endswith("| 50 % | 50 % |")
    assert "| random | 1 | 120.0 |" in text  # one row: no interval
    assert not any(s.startswith("| ppo |") for s in lines)
    # Per-scenario J: mean over seeds, '*' for a collision, '-' for a missing cell, and no
    # column for a method without rows.
    assert "| Scenario | ga | random |" in text
    # A "|" or a line break in a scenario name stays inside its cell.
    assert "| a | 3.000* | - |" in text and "| b\\|c d | - | 1.250 |" in text


def test_markdown_change_is_against_chords_mean():
    rows = [_row("chord", seed=0, length_m=200.0, cost_total=8.0),
            _row("chord", seed=1, length_m=100.0, cost_total=12.0),
            _row("ga", seed=0, length_m=165.0, cost_total=2.0)]
    text = format_markdown(rows, ["chord", "ga"], ["s"], 2)
    header = next(s for s in text.splitlines() if s.startswith("| Method |"))
    assert header.endswith("| Δ length vs chord | Δ max curv. vs chord | Δ SR vs chord "
                           "| Δ J vs chord |")
    chord = next(s for s in text.splitlines() if s.startswith("| chord |"))
    ga = next(s for s in text.splitlines() if s.startswith("| ga |"))
    assert chord.endswith("| +0.0 % | +0.0 % | +0.0 % | +0.0 % |")
    assert ga.endswith("| +10.0 % | +0.0 % | +0.0 % | -80.0 % |")


def test_an_infinite_mean_is_shown_as_a_dash():
    text = format_markdown([_row("ga", cost_total=math.inf)], ["ga"], ["s"], 1)
    ga = next(s for s in text.splitlines() if s.startswith("| ga |"))
    assert ga.split(" | ")[6] == "-"

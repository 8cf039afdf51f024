"""Solution files: one writer, one reader, scipy's BSpline as the check."""

import dataclasses
import json
import re

import numpy as np
import pytest
from scipy.interpolate import BSpline

from uav_spline_env.evaluation import evaluate
from uav_spline_env.problem import Problem
from uav_spline_env.scenarios import wall_gap
from uav_spline_env.solution import Solution, SolutionError, read_solution, write_solution


@pytest.fixture(scope="module")
def solution():
    # Built here, not by a solver from agents: the library's tests use the library alone.
    problem = Problem.from_scenario(wall_gap())
    spline = problem.spline_from_knots(problem.chord_knots())
    return Solution(scenario=problem.scenario.name, method="chord", spline=spline,
                    evaluation=evaluate(problem, spline), compute_time_s=0.001, evaluations=1,
                    seed=3, history=(1.5,))


def test_round_trip_and_scipy_reproduces_the_curve(solution, tmp_path):
    path = tmp_path / "sub" / "sol.json"  # the folder is created
    write_solution(path, solution)
    back = read_solution(path)
    assert back.to_dict() == solution.to_dict()
    data = json.loads(path.read_text())
    curve = BSpline(np.array(data["knots"]), np.array(data["control_points"]), data["degree"])
    u = np.linspace(0, 1, 101)
    np.testing.assert_allclose(curve(u), solution.spline(u), atol=1e-9)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.pop("metrics"), "metrics: missing"),
        (lambda d: d["metrics"].pop("inside_bounds"), "metrics.inside_bounds: missing"),
        (lambda d: d.update(knots="nope"), "sol.json"),
        (lambda d: d["metrics"].update(length_m="abc"), "metrics.length_m: must be a number"),
        (lambda d: d["metrics"].update(collision_free=1), "metrics.collision_free: must be true"),
        (lambda d: d["cost"].update(total="3.5"), "cost.total: must be a number"),
        (lambda d: d["cost"]["terms"].update(data=None), "cost.terms.data: must be a number"),
        (lambda d: d.update(history=[1.0, True]), "history[1]: must be a number"),
        (lambda d: d.update(knots=["0"] * len(d["knots"])), "knots: must be a list of numbers"),
        (lambda d: d.update(evaluations="3"), "evaluations: must be an integer"),
        (lambda d: d.update(seed="0"), "seed: must be an integer"),
        (lambda d: d.update(inputs=5), "inputs: must be a string"),
        (lambda d: d["knots"].__setitem__(5, 2.0), "knots[6]: "),
        (lambda d: d.update(knots=[2 * t for t in d["knots"]]), "knots: must start with"),
        (lambda d: d.update(control_points=[p[:2] for p in d["control_points"]]),
         "control_points: must be (n, 3)"),
        (lambda d: d["control_points"][3].pop(), "control_points: must be a list of numbers"),
        (lambda d: d.update(scenario=5), "scenario: must be a string"),
        (lambda d: d.update(method=[1]), "method: must be a string"),
        (lambda d: d.update(metrics=[1]), "metrics: must be a JSON object"),
        (lambda d: d.update(cost="3"), "cost: must be a JSON object"),
        (lambda d: d["cost"].update(terms={}), "cost.terms: must name the terms"),
        (lambda d: d.update(evaluations=-5), "evaluations: must be >= 0"),
        (lambda d: d["metrics"].update(compute_time_s=-1), "metrics.compute_time_s: must be >= 0"),
    ],
)
def test_a_damaged_file_is_refused_naming_it_and_the_field(solution, tmp_path, edit, message):
    data = solution.to_dict()
    edit(data)
    path = tmp_path / "sol.json"
    path.write_text(json.dumps(data))
    with pytest.raises(SolutionError, match=re.escape(message)):
        read_solution(path)
    path.write_text("{trunc")
    with pytest.raises(SolutionError, match="cannot read"):
        read_solution(path)


def test_a_file_that_is_no_object_is_refused(tmp_path):
    path = tmp_path / "sol.json"
    path.write_text("[1]")
    with pytest.raises(SolutionError, match="top level: must be a JSON object"):
        read_solution(path)


def _strict(text: str):
    """JSON as a strict parser reads it: no NaN, Infinity or -Infinity."""
    def refuse(name):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def test_a_file_is_strict_json_without_obstacles_too(solution, tmp_path):
    problem = Problem.from_scenario(dataclasses.replace(wall_gap(), obstacles=()))
    spline = problem.spline_from_knots(problem.chord_knots())
    free = dataclasses.replace(solution, spline=spline, evaluation=evaluate(problem, spline),
                               history=(np.inf, 2.0))
    assert free.evaluation.metrics.min_clearance_m == np.inf
    path = tmp_path / "free.json"
    write_solution(path, free)
    data = _strict(path.read_text())
    assert data["metrics"]["min_clearance_m"] is None and data["history"] == [None, 2.0]
    back = read_solution(path)
    assert back.evaluation.metrics.min_clearance_m == np.inf and back.history == (np.inf, 2.0)
    assert back.to_dict() == free.to_dict()
    write_solution(tmp_path / "sol.json", solution)  # with obstacles
    _strict((tmp_path / "sol.json").read_text())


def test_a_nan_the_format_has_no_place_for_is_refused_and_nothing_written(solution, tmp_path):
    bad = dataclasses.replace(solution, evaluation=dataclasses.replace(solution.evaluation,
                                                                       total=float("nan")))
    path = tmp_path / "bad.json"
    with pytest.raises(ValueError, match=re.escape("cost.total: must be finite")):
        write_solution(path, bad)
    assert not path.exists() and not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.replace('"total": ', '"total": NaN, "x": ', 1), "cost.total: must be finite"),
        (lambda t: t.replace('"length_m": ', '"length_m": -Infinity, "x": ', 1),
         "metrics.length_m: must be finite"),
        (lambda t: t.replace('"min_clearance_m": ', '"min_clearance_m": -Infinity, "x": ', 1),
         "metrics.min_clearance_m: must be finite"),
    ],
)
def test_a_nan_or_infinity_read_is_refused_naming_the_field(solution, tmp_path, edit, message):
    path = tmp_path / "sol.json"
    write_solution(path, solution)
    path.write_text(edit(path.read_text()))
    with pytest.raises(SolutionError, match=re.escape(message)):
        read_solution(path)


def test_an_older_file_with_infinity_still_reads(solution, tmp_path):
    # Before the format was strict, a clearance to no obstacle was written as Infinity.
    path = tmp_path / "old.json"
    write_solution(path, solution)
    text = re.sub(r'"min_clearance_m": [^,]+', '"min_clearance_m": Infinity', path.read_text())
    path.write_text(text)
    assert read_solution(path).evaluation.metrics.min_clearance_m == np.inf

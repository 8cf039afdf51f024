"""Fixed-rule solvers return valid, honest solutions."""

import numpy as np
import pytest

from agents.registry import make_solver, registered_methods
from uav_spline_env.metrics import TOLERANCE_M
from uav_spline_env.problem import Problem
from uav_spline_env.scenarios import suite


@pytest.fixture(scope="module")
def problems():
    return [Problem.from_scenario(s) for s in suite("default")]


def test_registry_knows_the_baselines():
    assert {"polyline", "uniform", "chord", "fitpack"} <= set(registered_methods())
    with pytest.raises(KeyError, match="unknown method"):
        make_solver("nope")


@pytest.mark.parametrize("method", ["polyline", "uniform", "chord", "fitpack"])
def test_baselines_pin_the_ends_and_report_honestly(problems, method):
    solver = make_solver(method)
    for pb in problems:
        sol = solver.solve(pb, seed=0)
        s = sol.spline
        np.testing.assert_allclose(
            s(np.array([0.0, 1.0])), [pb.scenario.start, pb.scenario.goal], atol=1e-9
        )
        m = sol.evaluation.metrics
        assert m.collision_free == (m.min_clearance_m >= pb.scenario.buffer - TOLERANCE_M)
        assert sol.compute_time_s >= 0 and sol.method == method
        if method == "polyline":
            assert m.collision_free, pb.scenario.name


def test_plain_fits_cut_corners_and_say_so(problems):
    # The planner's track hugs obstacles; least-squares fits that ignore them collide
    # somewhere in the default suite, and the solutions must show it.
    flags = [make_solver("chord").solve(pb).evaluation.metrics.collision_free for pb in problems]
    assert not all(flags)


def test_fitpack_on_a_track_of_fewer_points_than_its_degree_needs():
    # A 50 m hop: the planner's track has 3 waypoints, FITPACK needs more than the degree.
    from uav_spline_env.world import Scenario

    scenario = Scenario("hop", ((0, 1000), (0, 1000), (0, 300)), (10, 10, 20), (60, 10, 20))
    problem = Problem.from_scenario(scenario)
    assert len(problem.waypoints) <= problem.degree
    sol = make_solver("fitpack").solve(problem)
    np.testing.assert_allclose(sol.spline(np.array([0.0, 1.0])), [[10, 10, 20], [60, 10, 20]])
    assert sol.evaluation.metrics.collision_free


@pytest.mark.parametrize(
    "method", ["uniform", "chord", "fitpack", "chord+refine", "ga", "ga+refine", "cmaes", "random"]
)
def test_the_smallest_spline_has_no_interior_knot_to_search(method):
    # n_control = degree + 1: one knot vector only. Searches score it and stop; none crashes
    # or returns a spline of another size.
    from uav_spline_env.config import SplineConfig

    if method == "cmaes":
        pytest.importorskip("cma")
    problem = Problem.from_scenario(suite("paper5")[0], spline=SplineConfig(n_control=4))
    sol = make_solver(method).solve(problem, seed=0)
    assert sol.spline.control_points.shape[0] >= 4 and np.isfinite(sol.evaluation.total)
    if method not in ("chord+refine", "ga+refine"):  # refinement may escalate
        assert sol.spline.control_points.shape == (4, 3) and len(sol.spline.knots) == 8
    if method in ("ga", "cmaes", "random"):
        assert sol.evaluations == 1

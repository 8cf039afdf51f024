"""CMA-ES, random search, the proposed ga+refine, and their registry entries."""

import numpy as np
import pytest

from agents import registry
from agents.ga import GAConfig, GARefineSolver
from agents.registry import SolverUnavailable, make_solver, registered_methods
from agents.search import CMAESSolver, RandomSearchSolver
from uav_spline_env.problem import Problem
from uav_spline_env.scenarios import wall_gap

NEW = ("chord+refine", "ga", "ga+refine", "cmaes", "random")


@pytest.fixture(scope="module")
def problem() -> Problem:
    return Problem.from_scenario(wall_gap())


@pytest.fixture(scope="module")
def chord_j(problem) -> float:
    return float(problem.cost_of_knots(problem.chord_knots())[0].total[0])


def test_registry_has_the_new_methods_with_equal_budgets():
    assert set(NEW) <= set(registered_methods())
    for name in NEW:
        assert make_solver(name).name == name
    ga = make_solver("ga").config
    assert ga.population * ga.generations == 6400
    assert make_solver("cmaes").evaluations == make_solver("random").evaluations == 6400


def test_unavailable_factory_raises_solver_unavailable(monkeypatch):
    monkeypatch.setitem(registry.METHODS, "ghost", "agents.no_such_module:Ghost")
    with pytest.raises(SolverUnavailable, match="ghost"):
        make_solver("ghost")


@pytest.mark.parametrize(
    "solver", [CMAESSolver(evaluations=320, popsize=16), RandomSearchSolver(evaluations=320)],
    ids=["cmaes", "random"],
)
def test_knot_searches_use_their_budget_and_beat_chord(problem, chord_j, solver):
    a = solver.solve(problem, seed=5)
    b = solver.solve(problem, seed=5)
    assert a.evaluations == 320
    np.testing.assert_array_equal(a.spline.knots, b.spline.knots)
    assert a.history == b.history and np.all(np.diff(a.history) <= 0)
    assert a.evaluation.total <= chord_j
    assert a.evaluation.total == pytest.approx(a.history[-1], rel=1e-9)
    np.testing.assert_allclose(a.spline.control_points[[0, -1]],
                               [problem.scenario.start, problem.scenario.goal])


def test_cmaes_refuses_a_budget_below_one_generation():
    with pytest.raises(ValueError, match="popsize <= evaluations"):
        CMAESSolver(evaluations=16, popsize=32)


def test_ga_refine_is_collision_free_and_beats_chord_refine(problem):
    fast = GARefineSolver(ga=GAConfig(population=32, generations=30), candidates=1,
                          polish=GAConfig(population=32, generations=10), polish_rounds=1)
    sol = fast.solve(problem, seed=0)
    ref = make_solver("chord+refine").solve(problem, seed=0)
    m = sol.evaluation.metrics
    assert m.collision_free and m.inside_bounds
    assert sol.evaluation.total < ref.evaluation.total
    np.testing.assert_array_equal(sol.spline.control_points[0], problem.scenario.start)
    np.testing.assert_array_equal(sol.spline.control_points[-1], problem.scenario.goal)
    assert sol.evaluations > 32 * 30 and sol.history[-1] == pytest.approx(sol.evaluation.total)

"""make_solution: the shared evaluator's verdict, plain types, and a file round trip."""

import json

import numpy as np
import pytest

from agents.registry import make_solver
from agents.solver import make_solution
from uav_spline_env.evaluation import evaluate
from uav_spline_env.problem import Problem
from uav_spline_env.scenarios import wall_gap
from uav_spline_env.solution import Solution, read_solution, write_solution


@pytest.fixture(scope="module")
def problem() -> Problem:
    return Problem.from_scenario(wall_gap())


@pytest.fixture(scope="module")
def spline(problem):
    return problem.spline_from_knots(problem.chord_knots())


def test_solution_carries_the_shared_evaluation(problem, spline):
    sol = make_solution(problem, "mine", spline, 0.25, 7, seed=3, history=[9.0, 4.0, 2.5])
    assert isinstance(sol, Solution)
    assert (sol.scenario, sol.method, sol.seed) == (problem.scenario.name, "mine", 3)
    assert sol.spline is spline
    assert sol.evaluation == evaluate(problem, spline)
    assert (sol.compute_time_s, sol.evaluations, sol.history) == (0.25, 7, (9.0, 4.0, 2.5))
    assert sol.inputs is None


def test_defaults_are_no_seed_and_no_history(problem, spline):
    sol = make_solution(problem, "mine", spline, 0.0, 1)
    assert sol.seed is None and sol.history == ()


def test_numpy_values_become_plain_python(problem, spline, tmp_path):
    sol = make_solution(problem, "mine", spline, np.float32(0.5), np.int64(12), seed=0,
                        history=np.array([3.0, 2.0], dtype=np.float32))
    assert type(sol.compute_time_s) is float and type(sol.evaluations) is int
    assert all(type(v) is float for v in sol.history) and sol.history == (3.0, 2.0)
    json.dumps(sol.to_dict())  # nothing numpy left in the file's mapping
    path = tmp_path / "sol.json"
    write_solution(path, sol)
    back = read_solution(path)
    assert back.to_dict() == sol.to_dict()
    assert back.evaluation.total == sol.evaluation.total


def test_a_polyline_solution_is_scored_as_a_polyline(problem):
    poly = problem.polyline()
    sol = make_solution(problem, "polyline", poly, 0.0, 0)
    assert sol.spline.degree == 1
    assert sol.evaluation.metrics.length_m == pytest.approx(problem.raw_length_m, rel=1e-9)
    assert sol.evaluation.collision_free


@pytest.mark.parametrize("method", ["ga", "ga+refine", "random", "cmaes", "ppo", "ppo+refine",
                                    "ppo+ga"])
def test_a_seeded_solver_refuses_a_seed_that_is_no_seed(problem, method):
    if method == "cmaes":
        pytest.importorskip("cma")
    solver = make_solver(method)
    # None drew a fresh stream per call (two GA runs differed); -1 failed inside numpy.
    for seed in (None, -1, True, 1.5):
        with pytest.raises(ValueError, match="seed: must be an integer >= 0"):
            solver.solve(problem, seed=seed)


def test_cmaes_checks_the_seed_also_without_interior_knots():
    pytest.importorskip("cma")
    from uav_spline_env.config import SplineConfig

    problem = Problem.from_scenario(wall_gap(), spline=SplineConfig(n_control=4))
    assert problem.n_interior == 0  # nothing to search: the solver returns the chord fit
    with pytest.raises(ValueError, match="seed: must be an integer >= 0"):
        make_solver("cmaes").solve(problem, seed=None)


_NO_COMPILE_SCRIPT = """
import gc, sys
from numba.core.registry import CPUDispatcher
from agents.registry import make_solver
from uav_spline_env.evaluation import warm_up
from uav_spline_env.problem import Problem
from uav_spline_env.scenarios import paper_like

warm_up()
problem = Problem.from_scenario(paper_like(9001))
solvers = [make_solver(m) for m in ("ga", "ppo", "ppo+refine", "chord+refine")]  # loads ppo
def signatures():
    return {d: len(d.signatures) for d in gc.get_objects() if isinstance(d, CPUDispatcher)}
before = signatures()
for s in solvers:
    s.solve(problem, seed=0)
after = signatures()
print(sorted(d.__name__ for d in after if after[d] != before.get(d, 0)))
"""


def test_a_solve_after_the_warm_up_compiles_nothing():
    # In a fresh process, as compare's workers are: a kernel compiled (or loaded from numba's
    # cache) inside a solve would be timed as compute, seconds on a cold machine.
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _NO_COMPILE_SCRIPT], capture_output=True,
                         text=True, timeout=300, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"

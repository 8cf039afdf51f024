"""GA knot search: determinism, elitism, batched fitness, valid chromosomes."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from agents import ga
from agents.ga import GAConfig, GASolver, distinct_best, run_ga
from uav_spline_env.bspline import repair_knots
from uav_spline_env.problem import Problem
from uav_spline_env.scenarios import paper_like

SMALL = GAConfig(population=16, generations=12)


@pytest.fixture(scope="module")
def problem() -> Problem:
    return Problem.from_scenario(paper_like(1))


def _valid(x: np.ndarray, min_gap: float) -> bool:
    gaps = np.diff(np.concatenate([np.zeros(x.shape[:-1] + (1,)), x,
                                   np.ones(x.shape[:-1] + (1,))], axis=-1), axis=-1)
    return bool(np.all(gaps >= min_gap * (1 - 1e-9)))


def test_ga_is_deterministic_for_a_seed(problem):
    a, b = run_ga(problem, SMALL, 3), run_ga(problem, SMALL, 3)
    np.testing.assert_array_equal(a.best, b.best)
    assert a.history == b.history and a.evaluations == b.evaluations
    c = run_ga(problem, SMALL, 4)
    assert not np.array_equal(a.population, c.population)


def test_elitism_best_never_gets_worse(problem):
    res = run_ga(problem, GAConfig(population=16, generations=25), 0)
    h = np.asarray(res.history)
    assert len(h) == res.generations
    assert np.all(np.diff(h) <= 0)
    # The reported best is what the fitness says, and no worse than the chord-length knots.
    assert res.best_cost == pytest.approx(problem.cost_of_knots(res.best)[0].total[0], rel=1e-12)
    assert res.best_cost <= problem.cost_of_knots(problem.chord_knots())[0].total[0]
    assert res.costs[0] == res.best_cost and np.all(np.diff(res.costs) >= 0)


def test_population_scored_in_one_call_per_generation(problem, cost_batches):
    cfg = GAConfig(population=16, generations=6, stall_generations=100, converged_window=100)
    res = run_ga(problem, cfg, 0)
    assert [b.shape for b in cost_batches] == [(16, problem.n_interior)] * 6
    assert res.evaluations == 16 * 6


def test_batched_fitness_equals_one_by_one(problem):
    rng = np.random.default_rng(0)
    pop = ga.initial_population(problem, 12, 0.6, rng)
    batch = problem.cost_of_knots(pop)[0]
    single = [problem.cost_of_knots(x[None])[0] for x in pop]
    np.testing.assert_allclose(batch.total, [s.total[0] for s in single], rtol=1e-10)
    for term in batch.terms:
        np.testing.assert_allclose(batch.terms[term], [s.terms[term][0] for s in single],
                                   rtol=1e-10, atol=1e-12)


def test_initial_population_and_offspring_are_valid(problem):
    rng = np.random.default_rng(1)
    pop = ga.initial_population(problem, 32, 0.6, rng)
    np.testing.assert_array_equal(pop[0], problem.chord_knots())
    np.testing.assert_allclose(pop[1], problem.repair(problem.uniform_knots()))
    assert _valid(pop, problem.min_gap)
    kids = ga._offspring(problem, pop, np.arange(32.0), 32, GAConfig(), rng)
    assert kids.shape == pop.shape and _valid(kids, problem.min_gap)


@settings(max_examples=200, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(1, 4), st.integers(1, 14)),
           elements=st.floats(-3.0, 3.0, allow_nan=False)),
    st.floats(1e-3, 0.9),
)
def test_repair_always_gives_valid_knot_vectors(x, fraction):
    # Any values, any order, any (realistic) minimum gap: sorted, strictly inside (0, 1),
    # every span >= min_gap, and a valid vector is kept (to rounding).
    q = x.shape[-1]
    min_gap = fraction / (q + 1)
    r = repair_knots(x, min_gap)
    assert r.shape == x.shape
    assert np.all(np.diff(r, axis=-1) > 0) and np.all((r > 0) & (r < 1))
    assert _valid(r, min_gap)
    np.testing.assert_allclose(repair_knots(r, min_gap), r, rtol=0, atol=1e-12)


def test_distinct_best_picks_separated_vectors():
    pop = np.array([[0.1, 0.5], [0.1001, 0.5], [0.3, 0.6], [0.2, 0.7]])
    costs = np.array([1.0, 1.1, 1.2, np.inf])
    np.testing.assert_array_equal(distinct_best(pop, costs, 3, 0.01), [0, 2])


def test_ga_solver_returns_an_honest_solution(problem):
    sol = GASolver(config=SMALL).solve(problem, seed=2)
    assert sol.method == "ga" and sol.seed == 2
    assert sol.evaluations == SMALL.population * len(sol.history)
    assert sol.evaluation.total == pytest.approx(sol.history[-1], rel=1e-9)
    np.testing.assert_allclose(sol.spline.control_points[[0, -1]],
                               [problem.scenario.start, problem.scenario.goal])


@pytest.mark.parametrize("kwargs", [{"elite": 0}, {"elite": 16}, {"population": 1},
                                    {"tournament": 0}, {"generations": 0}])
def test_config_refuses_settings_that_lose_the_best(kwargs):
    # Without an elite the best individual can be lost, and the result be worse than its
    # reported history.
    with pytest.raises(ValueError):
        GAConfig(**{"population": 16, **kwargs})

"""GA speed: a full GA run per scenario, and its batched fitness against scipy one by one.

For each scenario of a suite (default ``default``: paper5 + layouts), on one core:

* ``GA``        - :func:`agents.ga.run_ga`, population 64 x 100 generations with the early
  stops disabled (6,400 J evaluations), wall time;
* ``batched``   - the GA's fitness, :meth:`Problem.cost_of_knots` on a population of 64 knot
  vectors in one call, per individual;
* ``scipy 1x1`` - the same individuals scored one at a time the plain way:
  ``scipy.interpolate.make_lsq_spline`` (ends weighted 1e6, then pinned exactly) for the fit,
  and ``straightforward_cost`` of ``benchmarks/cost_eval.py`` (``BSpline`` evaluation, a Python
  loop over the obstacles, the term formulas written plainly) for J, per individual;
* ``GA overhead`` - the same GA run with a trivial fitness: the cost of selection, crossover,
  mutation, repair and bookkeeping alone.

All times are the minimum over repeats (the machine is shared and noisy). The median relative
difference of J between ``batched`` and ``scipy 1x1`` is printed too: both score the same thing
(the fits differ by the end pinning and a 1e-6 regulariser).

Run: ``python benchmarks/ga_speed.py [--suite default] [--repeat 3]``
"""

from __future__ import annotations

import os

# One core: the GA's claim is per core, and threaded BLAS on tiny matrices only adds overhead.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.interpolate import make_lsq_spline  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cost_eval import straightforward_cost  # noqa: E402

from agents.ga import GAConfig, initial_population, run_ga  # noqa: E402
from uav_spline_env.problem import Problem  # noqa: E402
from uav_spline_env.scenarios import suite  # noqa: E402

#: Full 100 generations: no early stop.
FULL_GA = GAConfig(stall_generations=10**9, converged_window=10**9)


def scipy_one_by_one(problem: Problem, interior: np.ndarray) -> np.ndarray:
    """J of each knot vector, fitted and scored one at a time with scipy, ``(P, q) -> (P,)``."""
    w = np.ones(len(problem.waypoints))
    w[[0, -1]] = 1e6
    out = np.empty(len(interior))
    for i, row in enumerate(interior):
        t = problem.full_knots(row)
        try:
            spl = make_lsq_spline(problem.params, problem.waypoints, t, k=problem.degree, w=w)
        except (ValueError, np.linalg.LinAlgError):
            out[i] = np.inf
            continue
        c = np.array(spl.c)
        c[0], c[-1] = problem.waypoints[0], problem.waypoints[-1]
        out[i] = straightforward_cost(problem, t, c)
    return out


def _trivial_fitness(interior: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return interior.sum(axis=1), np.zeros(len(interior), dtype=bool)


def _best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", default="default")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    print(f"GA: population {FULL_GA.population} x {FULL_GA.generations} generations "
          f"= {FULL_GA.population * FULL_GA.generations} evaluations; min of {args.repeat}")
    print(f"{'scenario':16s} {'GA (s)':>8s} {'batched':>12s} {'scipy 1x1':>12s} {'ratio':>7s} "
          f"{'GA overhead':>12s} {'dJ (median)':>12s}")
    ga_times, ratios = [], []
    for scenario in suite(args.suite):
        problem = Problem.from_scenario(scenario)
        pop = initial_population(problem, FULL_GA.population, FULL_GA.init_scale,
                                 np.random.default_rng(0))
        t_ga = _best(lambda p=problem: run_ga(p, FULL_GA, 0), args.repeat)
        t_over = _best(lambda p=problem: run_ga(p, FULL_GA, 0, fitness=_trivial_fitness),
                       args.repeat)
        t_batch = _best(lambda p=problem, x=pop: p.cost_of_knots(x), 3 * args.repeat)
        t_plain = _best(lambda p=problem, x=pop: scipy_one_by_one(p, x), args.repeat)
        J_batch = problem.cost_of_knots(pop)[0].total
        J_plain = scipy_one_by_one(problem, pop)
        ok = np.isfinite(J_plain)
        rel = np.median(np.abs(J_batch[ok] - J_plain[ok]) / np.abs(J_plain[ok]))
        P = len(pop)
        ga_times.append(t_ga)
        ratios.append(t_plain / t_batch)
        print(f"{scenario.name:16s} {t_ga:8.3f} {t_batch / P * 1e6:9.1f} us "
              f"{t_plain / P * 1e6:9.1f} us {t_plain / t_batch:6.1f}x {t_over * 1e3:9.1f} ms "
              f"{rel:12.1e}")
    print(f"GA per scenario: mean {np.mean(ga_times):.3f} s, max {np.max(ga_times):.3f} s; "
          f"batched vs scipy 1x1: min {np.min(ratios):.1f}x, mean {np.mean(ratios):.1f}x")


if __name__ == "__main__":
    main()

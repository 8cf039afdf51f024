"""How ``ppo`` decodes the shipped policy: one round of draws against two, with and without
the chord-length knots, at one temperature or two, with and without knot warping after the
draws (:mod:`agents.warp`), and warping from the chord-length knots without the policy.

Every variant draws the same number of knot vectors (``ppo``'s 40 by default) from the same
policy (warping then scores its own, counted in the mean evaluations printed),
on the validation scenarios (``paper_like`` seeds 5096-5127: train range, outside the bank,
the set ``ppo``'s settings were chosen on) and the test split, each with several seeds. Per
variant and set it prints the median over scenarios of J / J(ga) (the mean over seeds of
that median, and its range), the geometric mean of J / J(ga), and the median of
time(ga) / time(variant) (the variant's median over its seeds, warm, against the GA's one
warm solve; a single solve in ``compare`` is slower), all in the same run.
``--scenarios DIR`` adds a folder of scenario files.

Run: ``python benchmarks/ppo_decoding.py [--seeds 8] [--n-test 24] [--scenarios DIR]``
(about 5 minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits

from agents.ga import GASolver
from agents.learned import DEFAULT_SAMPLES, PPOSolver
from agents.warp import warp_search
from uav_spline_env.envs.scenario_source import fit_chord
from uav_spline_env.evaluation import warm_up
from uav_spline_env.problem import Problem
from uav_spline_env.scenarios import bank, paper_like, scenario_sources

VALIDATION_SEEDS = range(5096, 5128)

#: The variants, as PPOSolver settings; the first is the decoding ``ppo`` used first.
VARIANTS = {
    "one round, T 2": dict(temperatures=(2.0,), chord=False, local_fraction=0.0,
                           warp_rounds=0),
    "one round, T 2, + chord": dict(temperatures=(2.0,), local_fraction=0.0, warp_rounds=0),
    "one round, T 2/3, + chord": dict(local_fraction=0.0, warp_rounds=0),
    "two rounds (2/3 + 1/3), T 2/3, + chord": dict(warp_rounds=0),
    "two rounds, T 2, no chord": dict(temperatures=(2.0,), chord=False, warp_rounds=0),
    "two rounds, T 2/3, + chord, + warping (ppo)": {},
}
#: Warping from the chord-length knots, without the policy.
CHORD_WARP = "chord knots + warping, no policy"


def chord_warp(problem: Problem, rng: np.random.Generator) -> tuple[np.ndarray, int]:
    """The chord-length fit, then :func:`agents.warp.warp_search` (``rng`` unused)."""
    chord = fit_chord(problem)
    res = warp_search(problem, chord.knots, chord.control_points,
                      float(chord.cost.total[0]), chord.cost.samples["obstacle"][0])
    return res.knots, 1 + res.evaluations


def run_set(name: str, problems: list[Problem], n_seeds: int, samples: int) -> None:
    ga = GASolver()
    j_ga, t_ga = [], []
    for p in problems:
        sol = ga.solve(p, seed=0)
        j_ga.append(sol.evaluation.total)
        t_ga.append(sol.compute_time_s)
    j_ga, t_ga = np.array(j_ga), np.array(t_ga)
    solvers = {k: PPOSolver(samples=samples, **v).best_knots for k, v in VARIANTS.items()}
    solvers[CHORD_WARP] = chord_warp
    ratio = {k: np.empty((len(problems), n_seeds)) for k in solvers}
    times = {k: np.empty((len(problems), n_seeds)) for k in solvers}
    evals = {k: np.empty((len(problems), n_seeds)) for k in solvers}
    for i, p in enumerate(problems):
        for k, solve in solvers.items():
            for seed in range(n_seeds):
                t0 = time.perf_counter()
                knots, evals[k][i, seed] = solve(p, np.random.default_rng(seed))
                dt = time.perf_counter() - t0
                times[k][i, seed] = dt
                j = p.cost_of_knots(knots[None])[0].total[0]
                ratio[k][i, seed] = j / j_ga[i]
    print(f"\n{name} ({len(problems)} scenarios, {n_seeds} seeds, {samples} knot vectors)")
    print(f"{'variant':46s} {'median J/J_ga':>14s} {'seed range':>13s} {'geo mean':>9s} "
          f"{'t_ga/t':>7s} {'evaluations':>11s}")
    for k in solvers:
        med = np.median(ratio[k], axis=0)
        geo = float(np.exp(np.log(ratio[k]).mean()))
        print(f"{k:46s} {med.mean():14.3f} {med.min():6.3f}-{med.max():6.3f} {geo:9.3f} "
              f"{np.median(t_ga / np.median(times[k], axis=1)):7.1f} {evals[k].mean():11.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--n-test", type=int, default=24)
    ap.add_argument("--samples", type=int, default=DEFAULT_SAMPLES)
    ap.add_argument("--scenarios", default=None, help="also a folder of scenario files")
    args = ap.parse_args()
    threadpool_limits(1)
    warm_up()
    sets = {
        "validation": [paper_like(s) for s in VALIDATION_SEEDS],
        "test split": bank("test", args.n_test),
    }
    if args.scenarios:
        sets[args.scenarios] = [s for s, _ in scenario_sources(args.scenarios, "--scenarios")]
    for name, scenarios in sets.items():
        run_set(name, [Problem.from_scenario(s) for s in scenarios], args.seeds, args.samples)


if __name__ == "__main__":
    main()

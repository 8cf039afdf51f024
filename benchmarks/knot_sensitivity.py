"""How precisely must a one-shot policy place the knots to match the GA?

For each test-split scenario, the GA's knots (seed 0) are mapped to ``UavSplinePlace-v0``'s
action space (:func:`~uav_spline_env.envs.uav_spline_place.action_from_knots`, with the shipped
policy's ``alpha``) and perturbed by isotropic Gaussian noise of standard deviation ``sigma``
in action units (``exp(alpha * sigma)`` in gap ratio). Printed per ``sigma``, as medians over
the scenarios of J / J(ga):

* one perturbed placement (what a policy whose mean is ``sigma`` off gets from one inference),
* the best of 48 perturbed placements (what ``ppo``'s 48 draws would get if centred that
  close to the GA's knots).

Then the shipped policy for comparison: its mean action's RMS distance from the GA's action
(the free additive constant removed; the same for the chord-length knots), its greedy and
best-of-48 J / J(ga), and how far a second GA seed lands from the first (the optimum's
reproducibility). Last, whether a local search closes the gap from ``ppo``'s best draw
(before its knot warping, :mod:`agents.warp`, itself such a search): a
compass (pattern) search in action space — every coordinate moved by ``+-delta`` in one
batched call, the best move taken, ``delta`` halved when none improves — for a budget of
``LOCAL_BUDGETS`` more J evaluations.

Run: ``python benchmarks/knot_sensitivity.py [--n-test 24] [--draws 48]``
"""

from __future__ import annotations

import argparse

import numpy as np
from threadpoolctl import threadpool_limits

from agents.ga import run_ga
from agents.learned import PPOSolver, load_policy
from uav_spline_env.envs.scenario_source import prepare_problem
from uav_spline_env.envs.uav_spline_place import (
    action_from_knots,
    knots_from_action,
    observation,
    observation_layout,
)
from uav_spline_env.evaluation import warm_up
from uav_spline_env.problem import Problem
from uav_spline_env.scenarios import bank

SIGMAS = (0.02, 0.05, 0.07, 0.1, 0.15, 0.2, 0.35)
#: J evaluations of the local search after ``ppo``'s draws.
LOCAL_BUDGETS = (48, 96, 192)


def compass_search(cost, a0: np.ndarray, j0: float, budget: int, delta: float = 0.1):
    """Lowest J found by a compass search from action ``a0`` within ``budget`` evaluations.

    ``cost`` maps a batch of actions ``(P, A)`` to their J ``(P,)``.
    """
    a, j, used, n = a0.copy(), j0, 0, a0.size
    while used + 2 * n <= budget and delta > 1e-3:
        cand = np.repeat(a[None], 2 * n, axis=0)
        cand[np.arange(n), np.arange(n)] += delta
        cand[n + np.arange(n), np.arange(n)] -= delta
        js = cost(np.clip(cand, -1.0, 1.0))
        used += 2 * n
        i = int(np.argmin(js))
        if js[i] < j:
            a, j = cand[i], float(js[i])
        else:
            delta *= 0.5
    return j


def centred_rms(a: np.ndarray, b: np.ndarray) -> float:
    """RMS of ``a - b`` with the constant offset (which the action map ignores) removed."""
    d = np.clip(a, -1.0, 1.0) - np.clip(b, -1.0, 1.0)
    return float(np.sqrt(np.mean((d - d.mean()) ** 2)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-test", type=int, default=24)
    ap.add_argument("--draws", type=int, default=48)
    args = ap.parse_args()
    threadpool_limits(1)
    warm_up()
    policy = load_policy(None)
    ppo = PPOSolver(warp_rounds=0)  # the draws' best: the start of both local searches
    single = {s: [] for s in SIGMAS}
    best = {s: [] for s in SIGMAS}
    rows: dict[str, list[float]] = {
        "rms": [], "chord rms": [], "greedy": [], "ppo": [], "ga seed 1": []}
    local: dict[int, list[float]] = {b: [] for b in LOCAL_BUDGETS}
    for sc in bank("test", args.n_test):
        p = Problem.from_scenario(sc)
        ga = run_ga(p, rng=0)
        j_ga = ga.best_cost
        entry = prepare_problem(p, policy.n_bins)
        target = action_from_knots(p, ga.best, policy.alpha, entry.chord_knots)
        rng = np.random.default_rng(0)
        for s in SIGMAS:
            a = np.clip(target + s * rng.standard_normal((args.draws, target.size)), -1.0, 1.0)
            j = p.cost_of_knots(knots_from_action(p, a, policy.alpha, entry.chord_knots))[0].total
            single[s].append(float(np.median(j)) / j_ga)
            best[s].append(float(j.min()) / j_ga)
        mean, _ = policy.action_distribution(
            observation(entry, observation_layout(p.n_interior, policy.n_bins)))
        rows["rms"].append(centred_rms(mean, target))
        rows["chord rms"].append(centred_rms(np.zeros_like(target), target))
        greedy = knots_from_action(p, np.clip(mean, -1.0, 1.0), policy.alpha, entry.chord_knots)
        rows["greedy"].append(float(p.cost_of_knots(greedy)[0].total[0]) / j_ga)
        knots, _ = ppo.best_knots(p, np.random.default_rng(0))
        j_ppo = float(p.cost_of_knots(knots)[0].total[0])
        rows["ppo"].append(j_ppo / j_ga)

        def cost(actions, p=p, entry=entry):
            return p.cost_of_knots(knots_from_action(p, actions, policy.alpha,
                                                     entry.chord_knots))[0].total

        start = action_from_knots(p, knots, policy.alpha, entry.chord_knots)
        for b in LOCAL_BUDGETS:
            local[b].append(compass_search(cost, start, j_ppo, b) / j_ga)
        rows["ga seed 1"].append(run_ga(p, rng=1).best_cost / j_ga)

    n = args.n_test
    print(f"GA knots perturbed in action space (alpha {policy.alpha:g}; test split, {n} "
          f"scenarios; medians of J / J_ga)")
    print(f"{'sigma':>6s} {'gap ratio':>10s} {'one placement':>14s} "
          f"{f'best of {args.draws}':>11s}")
    for s in SIGMAS:
        print(f"{s:6.2f} {np.exp(policy.alpha * s):10.3f} {np.median(single[s]):14.2f} "
              f"{np.median(best[s]):11.2f}")
    print(f"\nshipped policy: mean action RMS {np.median(rows['rms']):.3f} from the GA's "
          f"(median over scenarios); greedy J/J_ga {np.median(rows['greedy']):.2f}; "
          f"ppo ({ppo.samples} draws) {np.median(rows['ppo']):.2f}")
    print(f"chord-length knots (the zero action): RMS {np.median(rows['chord rms']):.3f} "
          "from the GA's")
    print(f"GA seed 1 / GA seed 0: median {np.median(rows['ga seed 1']):.3f}, "
          f"75th percentile {np.percentile(rows['ga seed 1'], 75):.3f}")
    print("compass search from ppo's best draw: " + ", ".join(
        f"+{b} evaluations {np.median(local[b]):.2f}" for b in LOCAL_BUDGETS)
        + " (median J / J_ga)")


if __name__ == "__main__":
    main()

"""GA versus learned knot policies, on the test split, paper5 and (for the gap) the train split.

For each scenario set, every method is run on the same problems and compared with ``ga``:
the median of J(method) / J(ga), the median of time(ga) / time(method), the collision-free
rate and the mean J. The train-versus-test gap of the policy is the difference of its median
J ratio on the two splits. Then the compute frontier on the test split: the GA cut short after
``g`` generations, ``ppo`` with ``K`` samples and ``ppo+ga`` with ``g`` generations, each as
J / J(full ga) against its share of the full GA's time and evaluations. Also draws the
training curve of the shipped policy (``agents/policies/ppo_place/evaluations.npz``) to
``--figure``.

``--obstacles 3,6,10,15,20,25`` runs instead the obstacle-count sweep: ``--n-per-count``
paper-like scenarios per count (seeds 20000 + 100 * count + i, outside the train and test
splits), ``ga``, ``ppo`` and ``ppo+refine`` on each, and per count the medians of J(ppo) /
J(ga) and time(ga) / time(ppo), the GA's median number of generations (it stops early once
its best is feasible and converged, or after 30 generations without gain) and each method's
collision-free count: where the policy matches the GA, and at what share of its compute.

Run: ``python benchmarks/ga_vs_ppo.py [--n-test 16] [--n-train 8] [--figure FILE.png]``
or ``python benchmarks/ga_vs_ppo.py --obstacles 3,6,10,15,20,25 [--n-per-count 16]``
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from agents.ga import GAConfig, GASolver
from agents.learned import DEFAULT_POLICY_DIR, PPOGASolver, PPOSolver
from agents.registry import make_solver
from uav_spline_env.evaluation import warm_up
from uav_spline_env.problem import Problem
from uav_spline_env.scenarios import bank, paper_like, suite

METHODS = (
    "ga", "ga+refine", "ppo-greedy", "ppo", "ppo+refine", "ppo+ga", "ppo-refine-env", "chord"
)


def solve_all(scenarios, solvers) -> dict[str, dict[str, np.ndarray]]:
    """Every solver on every scenario (seed 0): J, compute time, collision-free, evaluations."""
    out: dict[str, dict[str, list]] = {m: {"J": [], "t": [], "free": [], "n": []} for m in solvers}
    warm_up()  # kernels compiled or loaded before any solver's clock starts
    for sc in scenarios:
        problem = Problem.from_scenario(sc)
        for m, solver in solvers.items():
            sol = solver.solve(problem, seed=0)
            out[m]["J"].append(sol.evaluation.total)
            out[m]["t"].append(sol.compute_time_s)
            out[m]["free"].append(sol.evaluation.metrics.collision_free)
            out[m]["n"].append(sol.evaluations)
    return {m: {k: np.asarray(v, dtype=float) for k, v in d.items()} for m, d in out.items()}


def run_set(name: str, scenarios, solvers) -> dict[str, dict[str, np.ndarray]]:
    res = solve_all(scenarios, solvers)
    ga = res["ga"]
    print(f"\n{name} ({len(scenarios)} scenarios)")
    print(f"{'method':12s} {'median J/J_ga':>14s} {'median t_ga/t':>14s} {'collision-free':>15s} "
          f"{'mean J':>9s} {'mean time s':>12s}")
    for m, d in res.items():
        print(f"{m:12s} {np.median(d['J'] / ga['J']):14.3f} {np.median(ga['t'] / d['t']):14.1f} "
              f"{d['free'].mean():15.2f} {d['J'].mean():9.2f} {d['t'].mean():12.4f}")
    return res


def frontier(scenarios) -> None:
    """J and compute of shortened searches and of the policy, against the full GA."""
    solvers = {"ga": GASolver()}
    for g in (5, 10, 20, 50):
        solvers[f"ga, {g} generations"] = GASolver(config=GAConfig(generations=g))
    for k in (1, 16, 40, 48, 128):
        solvers[f"ppo, {k} samples"] = PPOSolver(samples=k)
    for g in (2, 5, 10, 20):
        cfg = GAConfig(population=64, generations=g, stall_generations=g)
        solvers[f"ppo+ga, {g} generations"] = PPOGASolver(ga=cfg)
    rows = solve_all(scenarios, solvers)
    ga = rows.pop("ga")
    print(f"\ncompute frontier, test split ({len(scenarios)} scenarios; against the full ga)")
    print(f"{'method':26s} {'median J/J_ga':>14s} {'median t/t_ga':>14s} {'evaluations':>12s}")
    for m, d in rows.items():
        print(f"{m:26s} {np.median(d['J'] / ga['J']):14.3f} {np.median(d['t'] / ga['t']):14.4f} "
              f"{d['n'].mean():12.0f}")
    print(f"{'ga (full)':26s} {1.0:14.3f} {1.0:14.4f} {ga['n'].mean():12.0f}")


def obstacle_sweep(counts: list[int], n: int) -> None:
    """``ga``, ``ppo`` and ``ppo+refine`` on ``n`` paper-like scenarios per obstacle count."""
    solvers = {m: make_solver(m) for m in ("ga", "ppo", "ppo+refine")}
    population = GAConfig().population
    print(f"obstacle-count sweep ({n} paper-like scenarios per count)")
    print(f"{'obstacles':>9s} {'median J_ppo/J_ga':>18s} {'median t_ga/t_ppo':>18s} "
          f"{'ga generations':>15s} {'collision-free ga / ppo / ppo+refine':>37s}")
    for count in counts:
        scenarios = [paper_like(20000 + 100 * count + i, n_obstacles=count) for i in range(n)]
        res = solve_all(scenarios, solvers)
        ga, ppo = res["ga"], res["ppo"]
        free = " / ".join(f"{int(res[m]['free'].sum())}" for m in solvers)
        print(f"{count:9d} {np.median(ppo['J'] / ga['J']):18.2f} "
              f"{np.median(ga['t'] / ppo['t']):18.0f} {np.median(ga['n']) / population:15.0f} "
              f"{free + f' of {n}':>37s}")


def training_curve(figure: Path) -> None:
    data = np.load(DEFAULT_POLICY_DIR / "evaluations.npz")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5, 3), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    r = data["results"]
    ax.plot(data["timesteps"], r.mean(axis=1), marker="o")
    ax.fill_between(data["timesteps"], np.percentile(r, 25, axis=1),
                    np.percentile(r, 75, axis=1), alpha=0.3)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("log(J_chord / J) on the test split")
    ax.set_title("PPO on UavSplinePlace-v0 (mean, IQR)", fontsize=9)
    fig.tight_layout()
    figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure)
    print(f"training curve: {figure}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-test", type=int, default=16)
    ap.add_argument("--n-train", type=int, default=8)
    ap.add_argument("--figure", type=Path, default=Path("docs/training_curve.png"))
    ap.add_argument("--obstacles", default=None,
                    help="comma-separated obstacle counts: run the obstacle-count sweep only")
    ap.add_argument("--n-per-count", type=int, default=16)
    args = ap.parse_args()
    threadpool_limits(1)
    if args.obstacles:
        obstacle_sweep([int(c) for c in args.obstacles.split(",")], args.n_per_count)
        return
    solvers = {m: make_solver(m) for m in METHODS}
    test = run_set("test split", bank("test", args.n_test), solvers)
    run_set("paper5", suite("paper5"), solvers)
    train = run_set("train split", bank("train", args.n_train), solvers)
    gap = np.median(test["ppo"]["J"] / test["ga"]["J"]) - np.median(
        train["ppo"]["J"] / train["ga"]["J"])
    print(f"\nppo train-vs-test gap (median J/J_ga, test - train): {gap:+.3f}")
    frontier(bank("test", args.n_test))
    if (DEFAULT_POLICY_DIR / "evaluations.npz").exists():
        training_curve(args.figure)


if __name__ == "__main__":
    main()

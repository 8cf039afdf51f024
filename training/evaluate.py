"""Evaluate a trained knot policy: deterministic actions, saved normalisation, J and metrics.

``uav-spline evaluate --model DIR [--scenarios test|train|SUITE|DIR|FILE] [--n 32]`` runs the
policy in ``DIR`` (training statistics frozen, no reward normalisation: the solver reads the
saved observation statistics) deterministically, its mean action, on each scenario and prints
the same metrics as ``uav-spline compare``, with the chord-length baseline's J beside it.
A ``UavSplinePlace-v0`` policy places the knots once (``--samples K`` scores ``K`` placements
from it instead, in the ``ppo`` method's two rounds, and warps the best as it does); a
``UavSpline-v0`` policy is rolled out for its episode, as ``ppo-refine-env`` does.
``--csv FILE`` also writes the rows.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from training.errors import InputError, check_output

if TYPE_CHECKING:
    from uav_spline_env.world import Scenario

__all__ = ["add_arguments", "evaluate_policy", "run"]


def _scenarios(spec: str, n: int):
    from uav_spline_env.scenarios import SPLITS, SUITES, bank, scenario_sources

    if spec in SPLITS:
        try:
            return [(s, f"the {spec} split") for s in bank(spec, n)]
        except ValueError as exc:
            raise InputError(f"--n: {exc}") from None
    if spec not in SUITES and not Path(spec).exists():
        raise InputError(f"--scenarios: {spec!r} is not a split ({', '.join(SPLITS)}), a suite "
                         f"({', '.join(sorted(SUITES))}), a folder or a scenario file")
    return scenario_sources(spec, "--scenarios")


def evaluate_policy(
    model_dir: Path, scenarios: Sequence[Scenario], samples: int = 1
) -> list[dict[str, object]]:
    """One row per scenario: the policy's solution metrics and the chord baseline's J."""
    from agents.baselines import ChordSolver
    from agents.learned import DEFAULT_SAMPLES, PPORefineEnvSolver, PPOSolver, load_policy
    from agents.registry import SolverUnavailable
    from training.report import row_from_solution
    from uav_spline_env.config import CostConfig, SplineConfig
    from uav_spline_env.envs.scenario_source import cost_config_from
    from uav_spline_env.evaluation import warm_up
    from uav_spline_env.problem import Problem

    try:
        policy = load_policy(str(model_dir))
        if policy.env_id == "UavSpline-v0":
            if samples != 1:
                raise InputError("--samples: a UavSpline-v0 policy is rolled out deterministically")
            solver = PPORefineEnvSolver(name=f"{policy.algo}-refine-env", model_dir=str(model_dir))
        else:
            # Named as compare names them: the mean action is `ppo-greedy`, 40 samples `ppo`.
            name = {1: f"{policy.algo}-greedy", DEFAULT_SAMPLES: policy.algo}.get(
                samples, f"{policy.algo}-{samples}-samples")
            solver = PPOSolver(name=name, model_dir=str(model_dir), samples=samples)
    except SolverUnavailable as exc:
        raise InputError(f"--model: {exc}") from None
    chord = ChordSolver()
    # Scored, like the policy was trained, under its env's cost (a preset or the default).
    cost = cost_config_from(solver.policy.env_kwargs.get("cost", CostConfig()))
    spline = SplineConfig(n_control=solver.policy.n_control)
    warm_up()  # kernels compiled or loaded before the solver's clock starts
    rows = []
    for sc in scenarios:
        problem = Problem.from_scenario(sc, spline=spline, cost_config=cost)
        sol = solver.solve(problem, seed=0)
        row = row_from_solution(sol)
        row["chord_cost_total"] = chord.solve(problem).evaluation.total
        rows.append(row)
    return rows


def _format(rows: list[dict[str, object]]) -> str:
    head = ("scenario", "J", "J chord", "J/chord", "length m", "kappa max", "SR",
            "clear. m", "coll.-free", "time ms")
    lines = ["  ".join(f"{h:>12s}" for h in head)]
    for r in rows:
        j, jc = float(r["cost_total"]), float(r["chord_cost_total"])
        vals = (str(r["scenario"]), f"{j:.3f}", f"{jc:.3f}", f"{j / jc:.3g}",
                f"{r['length_m']:.1f}", f"{r['max_curvature_per_m']:.4f}",
                f"{r['straightness_ratio']:.4f}", f"{r['min_clearance_m']:.2f}",
                str(r["collision_free"]), f"{1e3 * float(r['compute_time_s']):.2f}")
        lines.append("  ".join(f"{v:>12s}" for v in vals))
    n = len(rows)
    if n:
        import numpy as np

        ratio = np.array([float(r["cost_total"]) / float(r["chord_cost_total"]) for r in rows])
        free = sum(bool(r["collision_free"]) for r in rows)
        lines.append(
            f"{n} scenarios: median J/chord {np.median(ratio):.3g}, better than chord on "
            f"{int((ratio < 1).sum())}/{n}, collision-free {free}/{n}, mean time "
            f"{1e3 * np.mean([float(r['compute_time_s']) for r in rows]):.2f} ms"
        )
    return "\n".join(lines)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", type=Path, required=True, help="folder written by uav-spline train")
    p.add_argument("--scenarios", default="test",
                   help="test, train or train-mixed (the env's bank splits; they win over a folder "
                        "of that name: write ./test for the folder), or as compare's --scenarios")
    p.add_argument("--n", type=int, default=32, help="scenarios drawn from a split (default 32)")
    p.add_argument("--samples", type=int, default=1,
                   help="placements drawn from the policy, best kept (default 1: its mean)")
    p.add_argument("--csv", type=Path, default=None, help="also write the rows to this CSV")


def run(args: argparse.Namespace) -> int:
    from agents.learned import MAX_SAMPLES

    if not args.model.exists():
        raise InputError(f"--model: {args.model} does not exist")
    if not (args.model / "model.zip").exists() and not args.model.is_file():
        raise InputError(f"--model: no model.zip in {args.model}")
    if args.n <= 0 or not 1 <= args.samples <= MAX_SAMPLES:
        raise InputError(f"--n must be positive and --samples in [1, {MAX_SAMPLES}]")
    if args.csv is not None:
        check_output(args.csv, "--csv", folder=False)
    from training.compare import plan_scenarios

    pairs = _scenarios(args.scenarios, args.n)
    plan_scenarios(pairs)  # a planner error names the file before the policy loads
    rows = evaluate_policy(args.model, [s for s, _ in pairs], args.samples)
    print(_format(rows))
    if args.csv is not None:
        from training.report import COLUMNS, write_rows

        write_rows(args.csv, rows, columns=[*COLUMNS, "chord_cost_total"])
    return 0

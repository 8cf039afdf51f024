"""The ``uav-spline`` command line.

Exit status: 0 on success, 2 on bad input (one line on stderr, nothing written), 130 when
interrupted (Ctrl-C or SIGTERM; finished work is kept), 1 on an internal error.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from training.arguments import n_control_int, seed_int
from training.errors import InputError, check_output

if TYPE_CHECKING:
    from uav_spline_env.solution import Solution

__all__ = ["main"]


def _smooth(args: argparse.Namespace) -> int:
    from agents.registry import SolverUnavailable, make_solver
    from uav_spline_env.config import SplineConfig, preset
    from uav_spline_env.evaluation import warm_up
    from uav_spline_env.io import load_scenario
    from uav_spline_env.planner import PlanningError
    from uav_spline_env.problem import Problem
    from uav_spline_env.solution import write_solution

    try:
        spline = SplineConfig(n_control=args.n_control)
    except ValueError as exc:
        raise InputError(f"--n-control: {exc}") from None
    try:
        cost_config = preset(args.preset)
    except ValueError as exc:
        raise InputError(f"--preset: {exc}") from None
    out = Path(args.out)
    check_output(out, "--out", folder=False)
    scenario = load_scenario(args.scenario)
    try:
        solver = make_solver(args.method)
    except KeyError as exc:
        raise InputError(f"--method: {exc.args[0]}") from None
    except SolverUnavailable as exc:
        raise InputError(f"--method: method {args.method!r} is unavailable: {exc}") from None
    trained = getattr(solver, "n_control", None)  # learned solvers fix it
    if trained is not None and trained != args.n_control:
        raise InputError(
            f"--n-control: method {args.method} was trained for {trained} control points, "
            f"got {args.n_control}"
        )
    try:
        problem = Problem.from_scenario(scenario, spline=spline, cost_config=cost_config)
    except PlanningError as exc:
        raise PlanningError(f"{args.scenario}: {exc}") from None
    warm_up()  # kernels compiled or loaded before the solver's clock starts
    solution = solver.solve(problem, seed=args.seed)
    try:
        write_solution(out, solution)
    except OSError as exc:
        raise InputError(f"--out: cannot write {out} ({exc.strerror or exc})") from None
    print(format_summary(solution))
    return 0


def format_summary(solution: Solution) -> str:
    """A few lines: metrics, J and its terms, collision-free."""
    m = solution.evaluation.metrics
    ev = solution.evaluation
    terms = "  ".join(f"{k}={v:.4g}" for k, v in ev.terms.items())
    return "\n".join(
        [
            f"{solution.scenario}  method={solution.method}  seed={solution.seed}",
            f"  length {m.length_m:.1f} m   max curvature {m.max_curvature_per_m:.4f} 1/m   "
            f"straightness {m.straightness_ratio:.4f}",
            f"  min clearance {m.min_clearance_m:.2f} m   collision_free={m.collision_free}   "
            f"inside_bounds={m.inside_bounds}",
            f"  max speed {m.max_speed_mps:.2f} m/s   max accel {m.max_accel_mps2:.2f} m/s^2",
            f"  J = {ev.total:.4f}   [{terms}]",
            f"  compute {solution.compute_time_s * 1e3:.2f} ms   "
            f"evaluations {solution.evaluations}",
        ]
    )


def _scenario(args: argparse.Namespace) -> int:
    from uav_spline_env.scenarios import SUITES, write_suite

    if args.suite not in SUITES:
        raise InputError(f"--suite: unknown name {args.suite!r} (valid: "
                         f"{', '.join(sorted(SUITES))})")
    check_output(Path(args.out), "--out", folder=True)
    paths = write_suite(args.suite, args.out)
    for p in paths:
        print(p)
    return 0


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, like every other input error."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} -h)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="uav-spline",
        description="Adaptive B-spline UAV path smoothing: solvers, RL, comparison.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("smooth", help="smooth one scenario with one method")
    p.add_argument("scenario", type=Path, help="scenario JSON file")
    p.add_argument("--method", required=True, help="solver name, e.g. chord or ga+refine")
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument("--out", type=Path, required=True, help="solution JSON to write")
    p.add_argument(
        "--n-control", type=n_control_int, default=14, help="control points (default 14)"
    )
    p.add_argument(
        "--preset", default="default", help="cost preset: default, surveillance, search_and_rescue"
    )
    p.set_defaults(func=_smooth)

    p = sub.add_parser("scenario", help="write a named scenario suite as files")
    p.add_argument("--suite", default="default", help="paper5, layouts or default")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.set_defaults(func=_scenario)

    for name, module in (
        ("compare", "training.compare"),
        ("train", "training.train"),
        ("evaluate", "training.evaluate"),
    ):
        mod = __import__(module, fromlist=["add_arguments"])
        p = sub.add_parser(name, help=(mod.__doc__ or "").strip().splitlines()[0])
        mod.add_arguments(p)
        p.set_defaults(func=mod.run)
    return parser


def _one_line(exc: BaseException) -> str:
    """The message on one line: a line break in it (a file name can hold one) escaped."""
    return str(exc).replace("\r", "\\r").replace("\n", "\\n")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (see the module docstring)."""
    try:
        return _main(argv)
    except KeyboardInterrupt:
        # Before a command started: importing numpy, scipy and torch takes seconds.
        print("uav-spline: interrupted", file=sys.stderr)
        return 130


def _main(argv: Sequence[str] | None) -> int:
    from threadpoolctl import threadpool_limits

    from uav_spline_env.io import ScenarioError
    from uav_spline_env.planner import PlanningError

    parser = build_parser()
    args = parser.parse_args(argv)
    # The arrays here are small: threaded BLAS only adds contention (L-BFGS-B was seen 100x
    # slower with it on a loaded machine); parallelism comes from worker processes instead.
    threadpool_limits(1)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.func(args) or 0)
    except (InputError, ScenarioError, PlanningError) as exc:
        print(f"uav-spline {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"uav-spline {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        logging.getLogger(__name__).debug("internal error", exc_info=True)
        print(
            f"uav-spline {args.command}: internal error: {type(exc).__name__}: {_one_line(exc)}",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())

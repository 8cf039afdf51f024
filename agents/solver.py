"""The solver protocol and the one place a solver's result becomes a `Solution`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from uav_spline_env.bspline import Spline
from uav_spline_env.evaluation import evaluate
from uav_spline_env.problem import Problem
from uav_spline_env.solution import Solution

__all__ = ["Solver", "make_solution"]


class Solver(Protocol):
    """Anything that turns a problem into a solution.

    A solver whose result also depends on files it loads (a trained policy) says so with a
    ``fingerprint`` string attribute, a digest of their content; its ``repr`` covers the rest
    of its configuration. ``uav-spline compare`` reuses a run only while both match.
    """

    name: str

    def solve(self, problem: Problem, *, seed: int = 0) -> Solution: ...


def make_solution(
    problem: Problem,
    method: str,
    spline: Spline,
    compute_time_s: float,
    evaluations: int,
    seed: int | None = None,
    history: Sequence[float] = (),
) -> Solution:
    """Evaluate ``spline`` with the shared evaluator and wrap it (evaluation time not counted)."""
    return Solution(
        scenario=problem.scenario.name,
        method=method,
        spline=spline,
        evaluation=evaluate(problem, spline),
        compute_time_s=float(compute_time_s),
        evaluations=int(evaluations),
        seed=seed,
        history=tuple(float(v) for v in history),
    )

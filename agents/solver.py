"""The solver protocol and the one place a solver's result becomes a `Solution`."""

from __future__ import annotations

from collections.abc import Sequence
from numbers import Integral
from typing import Protocol

import numpy as np

from uav_spline_env.bspline import Spline
from uav_spline_env.evaluation import evaluate
from uav_spline_env.problem import Problem
from uav_spline_env.solution import Solution

__all__ = ["Solver", "make_solution", "seeded_rng"]


class Solver(Protocol):
    """Anything that turns a problem into a solution.

    A solver whose result also depends on files it loads (a trained policy) says so with a
    ``fingerprint`` string attribute, a digest of their content; its ``repr`` covers the rest
    of its configuration. ``uav-spline compare`` reuses a run only while both match.
    """

    name: str

    def solve(self, problem: Problem, *, seed: int = 0) -> Solution: ...


def seeded_rng(seed: int) -> np.random.Generator:
    """The generator of a solve's ``seed``: an integer >= 0 (``None`` would draw a fresh
    stream each call, and a solver's result must follow from its seed), else ``ValueError``
    naming it."""
    if not isinstance(seed, Integral) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed: must be an integer >= 0, got {seed!r}")
    return np.random.default_rng(int(seed))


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

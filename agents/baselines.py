"""Fixed-rule solvers: the raw polyline and three fixed-knot least-squares fits.

None of them looks at obstacles: a fit that cuts a corner through a building is reported as
such (``collision_free = False``), never quietly repaired.
"""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import make_splprep

from agents.solver import make_solution
from uav_spline_env.problem import Problem
from uav_spline_env.solution import Solution

logger = logging.getLogger(__name__)

__all__ = ["ChordSolver", "FitpackSolver", "PolylineSolver", "UniformSolver", "fitpack_knots"]


@dataclass(frozen=True)
class PolylineSolver:
    """The planner's raw track, exported as a degree-1 B-spline (the paper's baseline)."""

    name: str = "polyline"

    def solve(self, problem: Problem, *, seed: int = 0) -> Solution:
        t0 = time.perf_counter()
        spline = problem.polyline()
        return make_solution(problem, self.name, spline, time.perf_counter() - t0, 0, seed)


@dataclass(frozen=True)
class UniformSolver:
    """Uniform interior knots, control points by the pinned least-squares fit."""

    name: str = "uniform"

    def solve(self, problem: Problem, *, seed: int = 0) -> Solution:
        t0 = time.perf_counter()
        spline = problem.spline_from_knots(problem.repair(problem.uniform_knots()))
        return make_solution(problem, self.name, spline, time.perf_counter() - t0, 1, seed)


@dataclass(frozen=True)
class ChordSolver:
    """Chord-length averaged knots (Piegl & Tiller eq. 9.69), pinned least-squares fit."""

    name: str = "chord"

    def solve(self, problem: Problem, *, seed: int = 0) -> Solution:
        t0 = time.perf_counter()
        spline = problem.spline_from_knots(problem.chord_knots())
        return make_solution(problem, self.name, spline, time.perf_counter() - t0, 1, seed)


def fitpack_knots(problem: Problem, smoothing_m: float | None = None) -> np.ndarray:
    """Interior knots chosen by FITPACK's smoothing spline (``scipy.interpolate.make_splprep``).

    Parameters
    ----------
    problem : Problem
    smoothing_m : float, optional
        RMS deviation FITPACK may leave, m; ``s = W * smoothing_m**2``. Defaults to the cost's
        ``data_scale_m``. The knot count is capped at the problem's (``nest``).

    Returns
    -------
    ndarray, shape (q',)
        FITPACK's interior knots, repaired; ``q'`` may be below the problem's ``q`` when
        FITPACK needs fewer knots.
    """
    sigma = problem.cost_config.data_scale_m if smoothing_m is None else smoothing_m
    W = len(problem.waypoints)
    k = problem.degree
    if W <= k:
        # FITPACK needs more points than the degree; so few need no interior knot anyway.
        return np.empty(0)
    with warnings.catch_warnings(record=True) as caught:
        # With the knot count capped FITPACK may stop short of fp = s and warn; its
        # approximation is still what we want (the best knots it found within the cap).
        warnings.simplefilter("always")
        spl, _ = make_splprep(
            problem.waypoints.T,
            u=problem.params,
            k=k,
            s=W * sigma**2,
            nest=max(problem.n_control + k + 1, 2 * k + 2),
        )
    for w in caught:
        logger.debug("FITPACK: %s", str(w.message).splitlines()[0])
    interior = np.asarray(spl.t[k + 1 : len(spl.t) - k - 1], dtype=float)
    interior = interior[(interior > 0) & (interior < 1)]
    q = problem.n_interior
    if len(interior) > q:
        # FITPACK places at least one knot once the fit misses s; keep q, evenly picked.
        interior = interior[np.round(np.linspace(0, len(interior) - 1, q)).astype(int)]
    return problem.repair(interior)


@dataclass(frozen=True)
class FitpackSolver:
    """FITPACK-adaptive knots (smoothing spline), refitted with the ends pinned."""

    name: str = "fitpack"
    smoothing_m: float | None = None

    def solve(self, problem: Problem, *, seed: int = 0) -> Solution:
        t0 = time.perf_counter()
        spline = problem.spline_from_knots(fitpack_knots(problem, self.smoothing_m))
        return make_solution(problem, self.name, spline, time.perf_counter() - t0, 1, seed)

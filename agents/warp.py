"""Knot warping: a local knot search that gathers knots where a spline breaks clearance.

The pinned least-squares fit of a sparse knot vector cuts the corners of the planner's
collision-free track, and where it cuts through an obstacle's buffer more knots would let it
follow the track. One round of warping takes a spline's interior knots and, for every width
in :data:`WARP_WIDTHS` and gain in :data:`WARP_GAINS`, moves them towards where its samples
break the clearance band or leave the airspace, each sample weighted by its share of J's
obstacle term (:func:`uav_spline_env.bspline.warp_knots`); the batch is fitted and scored in
one call and its best kept if it lowers J. The rounds stop when none does, or when the
obstacle term is less than half of J (:data:`MIN_OBSTACLE_SHARE`; then clearance is not
what makes J high, and warping rarely helped). It draws no random numbers, and it never
returns a higher J than it was given.

``ppo`` runs it after the policy's draws (:class:`agents.learned.PPOSolver`); from the
chord-length knots alone it does less well (the README's decoding table).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from uav_spline_env.bspline import warp_knots
from uav_spline_env.problem import Problem

__all__ = [
    "DEFAULT_WARP_ROUNDS",
    "MIN_OBSTACLE_SHARE",
    "WARP_GAINS",
    "WARP_WIDTHS",
    "WarpResult",
    "warp_search",
]

#: Rounds of warping ``ppo`` runs after its draws.
DEFAULT_WARP_ROUNDS = 2
#: Smoothing widths of the clearance profile, in mean knot spans.
WARP_WIDTHS = np.array([1 / 16, 1 / 4])
#: Gains: how strongly the knots gather where the profile lies. Widths and gains were chosen
#: on the validation scenarios: four widths (16 knot vectors a round) gained little more J
#: for a third more time (see the README).
WARP_GAINS = np.array([0.1, 0.3, 1.0, 3.0])
#: Least share of J in the obstacle term for a round of warping.
MIN_OBSTACLE_SHARE = 0.5


class WarpResult(NamedTuple):
    """The best spline :func:`warp_search` found (or the one it was given)."""

    knots: np.ndarray
    """Interior knots, shape ``(q,)``."""
    control_points: np.ndarray
    """Their pinned least-squares fit, shape ``(n, 3)``, m."""
    cost: float
    """Its J."""
    evaluations: int
    """Knot vectors fitted and scored by the search."""


def warp_search(
    problem: Problem,
    knots: np.ndarray,
    control_points: np.ndarray,
    cost: float,
    shares: np.ndarray,
    rounds: int = DEFAULT_WARP_ROUNDS,
    min_share: float = MIN_OBSTACLE_SHARE,
) -> WarpResult:
    """Up to ``rounds`` rounds of knot warping from one spline.

    Parameters
    ----------
    problem : Problem
    knots : ndarray, shape (q,)
        Repaired interior knots of the start.
    control_points : ndarray, shape (n, 3)
        Their pinned least-squares fit, m.
    cost : float
        Its J.
    shares : ndarray, shape (S,)
        Its samples' shares of J's obstacle term (``problem.cost(..., samples=True)``,
        ``samples["obstacle"]``); all 0 for a clear curve, which is returned as it is.
    rounds : int
        Most rounds, >= 0.
    min_share : float
        A round runs only while the obstacle term is at least this share of J.

    Returns
    -------
    WarpResult
        The lowest-J spline seen (the start when no round lowered J), and the number of
        knot vectors scored.
    """
    evaluations = 0
    w = problem.cost_config.weights.obstacle
    for _ in range(rounds):
        # Nothing to pull towards (or a curve whose samples overflowed), or clearance is
        # not what makes J high.
        if not (shares.any() and np.isfinite(shares).all()) or w * shares.sum() < min_share * cost:
            break
        cand = problem.repair(warp_knots(knots, shares, WARP_WIDTHS, WARP_GAINS))
        res, c = problem.cost_of_knots(cand, samples=True)
        evaluations += len(cand)
        i = int(np.argmin(res.ranked_total))
        if not res.total[i] < cost:
            break
        knots, control_points, cost = cand[i], c[i], float(res.total[i])
        shares = res.samples["obstacle"][i]
    return WarpResult(knots, control_points, cost, evaluations)

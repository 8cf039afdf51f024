"""The one evaluator: J, its terms and every metric of a spline on a problem."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from uav_spline_env.bspline import Spline, warp_knots
from uav_spline_env.cost import TERMS, cost, cost_and_gradient, gradient_bases
from uav_spline_env.metrics import Metrics, compute_metrics
from uav_spline_env.problem import Problem
from uav_spline_env.world import Box, Cylinder, Scenario

__all__ = ["Evaluation", "evaluate", "warm_up", "warm_up_problem"]


@dataclass(frozen=True)
class Evaluation:
    """Result of :func:`evaluate`.

    Attributes
    ----------
    total : float
        J.
    terms : dict of str to float
        Unweighted normalised terms (:data:`uav_spline_env.cost.TERMS`).
    metrics : Metrics
    """

    total: float
    terms: dict[str, float]
    metrics: Metrics

    @property
    def collision_free(self) -> bool:
        return self.metrics.collision_free


def evaluate(problem: Problem, spline: Spline) -> Evaluation:
    """Score one spline: J (on the cost samples) and the metrics (on the dense samples).

    A spline of the problem's degree with another control-point count (an escalated one) is
    scored with the samples for its own knot spans (:meth:`Problem.with_n_control`).
    """
    if spline.degree == problem.degree:
        problem = problem.with_n_control(spline.n_control)
    res = cost(problem, spline.knots, spline.control_points, spline.degree)
    terms = {name: float(res.terms[name][0]) for name in TERMS}
    metrics = compute_metrics(problem.scenario, spline, problem.cost_config.limits)
    return Evaluation(total=float(res.total[0]), terms=terms, metrics=metrics)


def warm_up_problem() -> Problem:
    """A small problem (two obstacles, a straight 12-waypoint track) that reaches every
    compiled kernel once: what the warm-ups run on."""
    scenario = Scenario(
        name="warm-up",
        bounds=((0.0, 100.0), (0.0, 100.0), (0.0, 50.0)),
        start=(5.0, 5.0, 10.0),
        goal=(95.0, 90.0, 20.0),
        obstacles=(
            Cylinder((50.0, 45.0), 8.0, (0.0, 40.0)),
            Box((20.0, 60.0, 0.0), (30.0, 70.0, 30.0)),
        ),
    )
    t = np.linspace(0.0, 1.0, 12)[:, None]
    return Problem(scenario, (1.0 - t) * scenario.start + t * np.asarray(scenario.goal))


@functools.cache
def warm_up() -> None:
    """Compile the core's numba kernels now, or load them from numba's on-disk cache.

    A kernel compiles on its first call (5-10 s once per machine) and later loads from the
    cache (a fraction of a second per process). Code that times solvers calls this first, so
    that no compute time includes either. Runs once per process; later calls return at once.
    """
    problem = warm_up_problem()
    # A batched fit and cost; two rows, since a batch of one is contiguous where a larger
    # one is not, and numba compiles each layout apart.
    knots = problem.chord_knots()
    res, c = problem.cost_of_knots(np.stack([knots, knots]), samples=True)
    spline = Spline(problem.full_knots(knots), c[0], problem.degree)
    warp_knots(knots, res.samples["obstacle"][0] + 1.0, 0.5, 1.0)
    problem.band.distance_and_gradient(problem.waypoints)
    # The refinement's exact gradient (its own compiled integrals).
    cost_and_gradient(problem, spline.knots, spline.control_points,
                      gradient_bases(problem, spline.knots, problem.degree))
    evaluate(problem, spline)  # single-spline cost, dense metrics
    evaluate(problem, problem.polyline())  # the degree-1 paths

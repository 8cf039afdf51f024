"""The one evaluator: J, its terms and every metric of a spline on a problem."""

from __future__ import annotations

from dataclasses import dataclass

from uav_spline_env.bspline import Spline
from uav_spline_env.cost import TERMS, cost
from uav_spline_env.metrics import Metrics, compute_metrics
from uav_spline_env.problem import Problem

__all__ = ["Evaluation", "evaluate"]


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
    """Score one spline: J (on the cost samples) and the metrics (on the dense samples)."""
    res = cost(problem, spline.knots, spline.control_points, spline.degree)
    terms = {name: float(res.terms[name][0]) for name in TERMS}
    metrics = compute_metrics(problem.scenario, spline, problem.cost_config.limits)
    return Evaluation(total=float(res.total[0]), terms=terms, metrics=metrics)

"""A `Problem`: one scenario, its raw waypoints and every setting a solver needs.

Built once per scenario and shared by the envs and every solver, so they all fit and score
splines the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from uav_spline_env.bspline import (
    Spline,
    chord_knots,
    clamp,
    fit_control_points,
    min_knot_gap,
    parameterize,
    repair_knots,
    uniform_knots,
)
from uav_spline_env.config import CostConfig, SplineConfig
from uav_spline_env.cost import TERMS, CostResult, cost
from uav_spline_env.planner import PlannerConfig, densify, raw_waypoints
from uav_spline_env.world import Scenario

__all__ = ["Problem"]


@dataclass(frozen=True, eq=False)
class Problem:
    """Scenario + raw waypoints + spline and cost settings.

    Parameters
    ----------
    scenario : Scenario
    waypoints : ndarray, shape (W, 3)
        The raw track (planner output or the scenario file's ``waypoints``), m. The first and
        last rows are the start and goal.
    spline : SplineConfig
    cost_config : CostConfig

    Attributes
    ----------
    params : ndarray, shape (W,)
        Waypoint parameters in [0, 1] (``spline.parameterization``).
    raw_length_m : float
        Length of the raw polyline, m (normaliser of the length and curvature terms).
    sample_params, sample_weights : ndarray, shape (S,)
        Uniform parameters where J samples the curve, and their trapezoidal weights (sum 1).
    eval_params : ndarray, shape (S + W,)
        ``sample_params`` then ``params``: everything the cost evaluates, in one pass.
    band : uav_spline_env.world.ClearanceBand
        Exact clearance within buffer + margin, used by the obstacle term.
    limit_scale, curvature_norm, weight_vector
        Constants of the cost (UAV limit ratios, curvature normaliser, term weights in
        :data:`~uav_spline_env.cost.TERMS` order).
    """

    scenario: Scenario
    waypoints: np.ndarray
    spline: SplineConfig = field(default_factory=SplineConfig)
    cost_config: CostConfig = field(default_factory=CostConfig)

    def __post_init__(self) -> None:
        wp = np.array(self.waypoints, dtype=float)
        if wp.ndim != 2 or wp.shape[1] != 3 or len(wp) < 2:
            raise ValueError(f"waypoints must be (W >= 2, 3), got {wp.shape}")
        bad = np.flatnonzero(~np.isfinite(wp).all(axis=1))
        if len(bad):
            raise ValueError(f"waypoints[{bad[0]}]: must be finite, got {wp[bad[0]].tolist()}")
        wp.setflags(write=False)
        object.__setattr__(self, "waypoints", wp)
        params = parameterize(wp, self.spline.parameterization)
        params.setflags(write=False)
        object.__setattr__(self, "params", params)
        raw = float(np.linalg.norm(np.diff(wp, axis=0), axis=1).sum())
        object.__setattr__(self, "raw_length_m", max(raw, 1e-9))
        spans = self.spline.n_control - self.spline.degree
        S = max(self.cost_config.n_samples, self.cost_config.samples_per_span * spans)
        u = np.linspace(0.0, 1.0, S)
        w = np.full(S, 1.0 / (S - 1))
        w[[0, -1]] *= 0.5
        object.__setattr__(self, "sample_params", u)
        object.__setattr__(self, "sample_weights", w)
        object.__setattr__(self, "eval_params", np.concatenate([u, params]))
        reach = self.scenario.buffer + self.cost_config.clearance_margin_m
        object.__setattr__(self, "band", self.scenario.clearance_band(reach))
        # Constants of the cost, computed once.
        cfg = self.cost_config
        lim = cfg.limits
        # Rows: speed over v_max, acceleration over a_max, curvature over kappa_max, speed
        # under v_min; each ratio is "scale * value + offset" (offsets -1, -1, -1, +1), violated
        # when positive.
        scale = np.array(
            [1 / lim.v_max_mps, 1 / lim.a_max_mps2, 1 / lim.kappa_max_per_m, -1 / lim.v_min_mps]
        )
        object.__setattr__(self, "limit_scale", tuple(float(v) for v in scale))
        norm = 1.0 / (cfg.curvature_scale_per_m**2 * self.raw_length_m)
        object.__setattr__(self, "curvature_norm", norm)
        w = cfg.weights
        weights = np.array([getattr(w, name) for name in TERMS])
        object.__setattr__(self, "weight_vector", weights)

    @classmethod
    def from_scenario(
        cls,
        scenario: Scenario,
        spline: SplineConfig | None = None,
        cost_config: CostConfig | None = None,
        planner: PlannerConfig | None = None,
    ) -> Problem:
        """Problem for a scenario: its file's waypoints, or the (cached) planner's track.

        A file's track that does not begin at ``start`` or end at ``goal`` gets them added, so
        the pinned fit always joins start to goal, and its segments longer than the planner's
        ``max_spacing_m`` are split into equal pieces (the polyline is unchanged; a sparse track
        would leave the least-squares fit underdetermined).
        """
        planner = planner or PlannerConfig()
        wp = np.asarray(raw_waypoints(scenario, planner), dtype=float)
        if not np.allclose(wp[0], scenario.start):
            wp = np.vstack([scenario.start, wp])
        if not np.allclose(wp[-1], scenario.goal):
            wp = np.vstack([wp, scenario.goal])
        wp[0], wp[-1] = scenario.start, scenario.goal
        if scenario.waypoints is not None:
            wp = densify(wp, planner.max_spacing_m)
        return cls(scenario, wp, spline or SplineConfig(), cost_config or CostConfig())

    def with_n_control(self, n_control: int) -> Problem:
        """This problem with another control-point count: same scenario, track and cost.

        J's sample count follows the knot spans (``CostConfig.samples_per_span``), so a
        spline with more control points than ``n_control`` (an escalated one) is scored on
        the copy for its own count; ``self`` when the count is unchanged.
        """
        if n_control == self.n_control:
            return self
        return replace(self, spline=replace(self.spline, n_control=n_control))

    # --- knots -----------------------------------------------------------------------------

    @property
    def degree(self) -> int:
        return self.spline.degree

    @property
    def n_control(self) -> int:
        return self.spline.n_control

    @property
    def n_interior(self) -> int:
        """Number of interior knots, ``n_control - degree - 1``."""
        return self.spline.n_control - self.spline.degree - 1

    @property
    def min_gap(self) -> float:
        """Minimum knot span kept by :meth:`repair`."""
        return min_knot_gap(self.n_interior, self.spline.min_gap_fraction)

    def repair(self, interior: np.ndarray) -> np.ndarray:
        """Sorted interior knots with spans >= :attr:`min_gap`, shape ``(..., q)``."""
        return repair_knots(interior, self.min_gap)

    def uniform_knots(self) -> np.ndarray:
        """Uniform interior knots, shape ``(q,)``."""
        return uniform_knots(self.n_control, self.degree)

    def chord_knots(self) -> np.ndarray:
        """Chord-length averaged interior knots (the paper's baseline), shape ``(q,)``."""
        return self.repair(chord_knots(self.params, self.n_control, self.degree))

    def full_knots(self, interior: np.ndarray) -> np.ndarray:
        """Clamped knot vector(s) from interior knots: ``(..., q) -> (..., q + 2 degree + 2)``."""
        return clamp(interior, self.degree)

    # --- fitting and scoring ---------------------------------------------------------------

    def fit(self, interior: np.ndarray, full: np.ndarray | None = None) -> np.ndarray:
        """Control points by the pinned least-squares fit, ``(q,) -> (n, 3)`` or
        ``(P, q) -> (P, n, 3)``. Interior knots must already be repaired; pass their
        ``full_knots`` too when already at hand."""
        knots = self.full_knots(interior) if full is None else full
        return fit_control_points(knots, self.params, self.waypoints, self.degree)

    def spline_from_knots(self, interior: np.ndarray) -> Spline:
        """The pinned least-squares spline for one interior knot vector."""
        return Spline(self.full_knots(interior), self.fit(interior), self.degree)

    def cost(
        self, knots: np.ndarray, control_points: np.ndarray, samples: bool = False
    ) -> CostResult:
        """J of one spline or a batch (full knot vectors); see :func:`uav_spline_env.cost.cost`."""
        return cost(self, knots, control_points, self.degree, samples)

    def cost_of_knots(
        self, interior: np.ndarray, samples: bool = False
    ) -> tuple[CostResult, np.ndarray]:
        """Fit and score a batch of interior knot vectors in one call (the GA's fitness).

        Parameters
        ----------
        interior : ndarray, shape (P, q)
            Repaired interior knots.
        samples : bool
            Also return the per-sample quantities (:attr:`CostResult.samples`).

        Returns
        -------
        CostResult
            ``total`` of shape ``(P,)``.
        control_points : ndarray, shape (P, n, 3)
        """
        interior = np.atleast_2d(interior)
        c = self.fit(interior)
        return cost(self, self.full_knots(interior), c, self.degree, samples), c

    def polyline(self) -> Spline:
        """The raw track as a degree-1 spline through the waypoints (at ``params``)."""
        # The waypoints' parameters with repeated points removed so the knots stay increasing.
        keep = np.r_[True, np.diff(self.params) > 0]
        u = self.params[keep]
        knots = np.r_[0.0, u, 1.0]
        return Spline(knots, self.waypoints[keep], 1)

"""The paper's metrics plus safety, measured on a dense sampling of the curve.

Definitions (DESIGN.md): path length ``L`` (sum of segment lengths of the densely sampled
curve); max curvature (``|C' x C''| / |C'|^3`` on the samples, its highest local maxima
refined by a local zoom, and the tangent's turn rate where it reverses between samples;
Menger curvature at the vertices of a polyline); straightness ratio
``L / |goal - start|``; min clearance (least exact signed distance to any obstacle, its lowest
local minima refined by the same zoom); ``collision_free = min_clearance >= buffer`` (to within
:data:`TOLERANCE_M` of round-off); and max
speed / acceleration when the curve is flown with ``t = u T``, ``T = L / v_cruise``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from uav_spline_env.bspline import Spline, evaluate_batch
from uav_spline_env.config import UavLimits
from uav_spline_env.cost import menger_curvature
from uav_spline_env.world import Scenario

__all__ = ["METRIC_SAMPLES", "TOLERANCE_M", "Metrics", "compute_metrics", "curvature"]

#: Round-off allowance of the safety tests, m: a curve that meets the buffer (or an airspace
#: wall) to within a nanometre touches it, as a start placed exactly on the buffer does; the
#: curve's evaluation there is off by ~1e-14 m either way.
TOLERANCE_M = 1e-9

#: Uniform parameter samples for the metrics (the knots are added to them); the extremes
#: (least clearance, largest curvature) are then refined locally, so a finer grid changes
#: max curvature by well under 1 % and the clearance by micrometres.
METRIC_SAMPLES = 4097
#: Samples inside every knot span, on top of the uniform ones: a span much shorter than their
#: spacing (a user's knot vector) can hold a curvature spike about 1/20 of its width.
SAMPLES_PER_SPAN = 32

#: Sampled curvature maxima refined by a local zoom (the clearance refines every gap between
#: samples that can hold a lower value: :func:`_min_clearance`).
_REFINED_MINIMA = 8

#: Relative positions of one zoom step's evaluations inside a bracket.
_ZOOM_GRID = np.linspace(0.0, 1.0, 33)
#: Bands beyond the buffer where the samples' clearance is taken from the scenario's
#: :class:`~uav_spline_env.world.ClearanceBand` (exact there) instead of every obstacle, m,
#: narrowest first (10 m is the cost's default margin, so that band is usually built already).
_BAND_REACHES_M = (10.0, 100.0)


@dataclass(frozen=True)
class Metrics:
    """Metrics of one curve (units in the names)."""

    length_m: float
    max_curvature_per_m: float
    straightness_ratio: float
    min_clearance_m: float
    collision_free: bool
    max_speed_mps: float
    max_accel_mps2: float
    inside_bounds: bool

    def as_dict(self) -> dict[str, float | bool]:
        return asdict(self)


def compute_metrics(scenario: Scenario, spline: Spline, limits: UavLimits) -> Metrics:
    """Measure a spline against a scenario.

    Parameters
    ----------
    scenario : Scenario
    spline : Spline
    limits : UavLimits
        Only ``v_cruise_mps`` is used (the flight time ``T = L / v_cruise``).

    Returns
    -------
    Metrics
    """
    k = spline.degree
    u = _sample_params(spline.knots)
    ders = evaluate_batch(spline.knots, spline.control_points, u, k, min(2, k))
    X, V = ders[0], ders[1]
    A = ders[2] if k >= 2 else np.zeros_like(X)
    step = np.diff(X, axis=0)
    chords = np.sqrt(np.einsum("ij,ij->i", step, step))
    length = float(chords.sum())
    direct = float(np.linalg.norm(np.subtract(scenario.goal, scenario.start)))
    T = length / limits.v_cruise_mps if length > 0 else 1.0
    sp = np.sqrt(np.einsum("ij,ij->i", V, V))
    if k == 1:
        verts = spline.control_points
        kappa = menger_curvature(verts)
        max_kappa = float(kappa.max(initial=0.0))
        max_speed = float(np.linalg.norm(V, axis=1).max() / T)
        # A polyline turns instantly; report the centripetal demand at cruise speed.
        max_accel = float(limits.v_cruise_mps**2 * max_kappa)
    else:
        knots, c = spline.knots, spline.control_points
        # Refined like the clearance: a near-stall of the parametrisation can hide a sharp
        # hook between samples.
        max_kappa = -_refined_min(
            lambda t: -curvature(*evaluate_batch(knots, c, t, k, 2)[1:]), u, -curvature(V, A)
        )
        max_kappa = max(max_kappa, _reversal_curvature(X, V, sp))
        max_speed = float(sp.max() / T)
        max_accel = float(np.sqrt(np.einsum("ij,ij->i", A, A).max()) / T**2)
    clearance = _min_clearance(scenario, spline, u, X, sp, chords)
    inside = bool(scenario.bounds_distance(X).min() >= -TOLERANCE_M)
    return Metrics(
        length_m=length,
        max_curvature_per_m=max_kappa,
        straightness_ratio=length / direct if direct > 0 else float("nan"),
        min_clearance_m=clearance,
        collision_free=bool(clearance >= scenario.buffer - TOLERANCE_M),
        max_speed_mps=max_speed,
        max_accel_mps2=max_accel,
        inside_bounds=inside,
    )


def _sample_params(knots: np.ndarray) -> np.ndarray:
    """The uniform samples, the knots, and :data:`SAMPLES_PER_SPAN` - 1 points inside every
    knot span (a span shorter than the uniform spacing would otherwise be seen only at its
    ends), sorted and unique."""
    t = np.unique(np.clip(knots, 0.0, 1.0))
    inside = t[:-1, None] + np.diff(t)[:, None] * (np.arange(1, SAMPLES_PER_SPAN)
                                                    / SAMPLES_PER_SPAN)
    return np.unique(np.concatenate([np.linspace(0.0, 1.0, METRIC_SAMPLES), t, inside.ravel()]))


def curvature(V: np.ndarray, A: np.ndarray) -> np.ndarray:
    """Curvature ``|V x A| / |V|^3`` of a curve from its first and second derivatives.

    Parameters
    ----------
    V, A : ndarray, shape (..., 3)
        ``C'(u)`` and ``C''(u)``.

    Returns
    -------
    ndarray, shape (...)
        1/m; 0 where the curve stalls (``|V| <= 1e-12``). From dot products: ``np.cross``
        and norms over a trailing axis of 3 are slow.
    """
    VV = np.einsum("...i,...i->...", V, V)
    VA = np.einsum("...i,...i->...", V, A)
    AA = np.einsum("...i,...i->...", A, A)
    num = np.sqrt(np.maximum(VV * AA - VA * VA, 0.0))
    return np.divide(num, VV * np.sqrt(VV), out=np.zeros_like(VV), where=VV > 1e-24)


def _reversal_curvature(X: np.ndarray, V: np.ndarray, speed: np.ndarray) -> float:
    """Turn rate where the tangent turns by more than 90 degrees between samples, 1/m (else 0).

    A stop-and-reverse along a straight line has ``C' x C'' = 0``, so the curvature formula
    sees nothing there, however sharp the cusp. The tangent's turn ``theta`` between
    neighbouring moving samples, over their chord, does: ``theta / chord`` (a smooth curve
    turns that fast only with a radius under about a sample spacing).
    """
    moving = speed > 1e-12 * speed.max(initial=0.0)
    Vm, Xm, sm = V[moving], X[moving], speed[moving]
    cos = np.einsum("ij,ij->i", Vm[:-1], Vm[1:]) / (sm[:-1] * sm[1:])
    sharp = cos < 0.0
    if not sharp.any():
        return 0.0
    theta = np.arccos(np.clip(cos[sharp], -1.0, 1.0))
    chord = np.linalg.norm(Xm[1:][sharp] - Xm[:-1][sharp], axis=1)
    return float((theta / np.maximum(chord, 1e-12)).max())


def _refined_min(fn, u: np.ndarray, values: np.ndarray) -> float:
    """Least value of ``fn`` along ``u``: the lowest sampled local minima, zoomed in on.

    Each of the :data:`_REFINED_MINIMA` lowest local minima of the samples ``values`` (ends
    included) is bracketed by the samples two away on either side and zoomed in on
    (:func:`_zoom`): a knot a rounding error away from a uniform sample makes a neighbour
    that brackets nothing (a peak beside such a pair was missed by 4.5 %).
    """
    left = np.r_[np.inf, values[:-1]]
    right = np.r_[values[1:], np.inf]
    cand = np.nonzero((values <= left) & (values <= right))[0]
    cand = cand[np.argsort(values[cand], kind="stable")][:_REFINED_MINIMA]
    lo = u[np.maximum(cand - 2, 0)]
    hi = u[np.minimum(cand + 2, len(u) - 1)]
    return _zoom(fn, lo, hi, float(values.min()))


def _zoom(fn, lo: np.ndarray, hi: np.ndarray, best: float) -> float:
    """The least of ``best`` and ``fn`` inside the brackets ``[lo, hi]``: each bracket narrowed
    sixteenfold five times on 33-point grids, vectorised over the brackets (to about 1e-9
    in ``u`` for a bracket of four metric samples)."""
    grid = _ZOOM_GRID
    rows = np.arange(len(lo))
    for _ in range(5):
        t = lo[:, None] + (hi - lo)[:, None] * grid
        vals = fn(t.ravel()).reshape(t.shape)
        best = min(best, float(vals.min(initial=np.inf)))
        step = (hi - lo) * (1.0 / (len(grid) - 1))
        centre = t[rows, vals.argmin(axis=1)] if len(lo) else lo
        lo, hi = np.maximum(centre - step, lo), np.minimum(centre + step, hi)
    return best


def _min_clearance(
    scenario: Scenario,
    spline: Spline,
    u: np.ndarray,
    X: np.ndarray,
    speed: np.ndarray,
    chords: np.ndarray,
) -> float:
    """Least clearance along the curve: dense samples, then every gap between two samples
    that can hold a lower value zoomed in on.

    The signed distance is 1-Lipschitz, so between samples ``i`` and ``i + 1``, an arc of
    length at most ``l``, it stays above ``(d_i + d_{i+1} - l) / 2``. Every gap whose bound is
    below the least sample is refined, however many there are: a dip between two samples
    cannot be passed over because other obstacles come closer at the samples. ``l`` is taken
    as 1.1 times the larger of the chord and the parametric speed times the gap in ``u``.

    Samples and zoom are measured with the narrowest of the scenario's clearance bands
    (exact within :data:`_BAND_REACHES_M` beyond the buffer) that reaches the curve, or
    against every obstacle when the whole curve is farther.
    """
    if len(scenario.obstacles) == 0:
        return float("inf")
    cap = np.inf
    for reach in _BAND_REACHES_M:
        band = scenario.clearance_band(scenario.buffer + reach)
        d = band.distance(X)
        # A band is exact below its reach and returns at least the reach beyond it, so it
        # serves the refinement once the curve comes within its reach.
        if d.min() < band.reach:
            measure, cap = band.distance, band.reach
            break
    else:
        measure = scenario.signed_distance
        d = measure(X)
    best = float(d.min())
    arc = 1.1 * np.maximum(chords, np.diff(u) * np.maximum(speed[:-1], speed[1:]))
    dc = np.minimum(d, cap)  # beyond the band's reach only ``reach`` is known to hold
    gaps = np.nonzero(0.5 * (dc[:-1] + dc[1:] - arc) < best)[0]
    knots, c, k = spline.knots, spline.control_points, spline.degree
    return _zoom(lambda t: measure(evaluate_batch(knots, c, t, k, 0)[0]), u[gaps], u[gaps + 1],
                 best)

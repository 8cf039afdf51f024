r"""The cost J of a spline (paper eq. 4, plus obstacle clearance and the airspace).

.. math::

    J = w_d J_{data} + w_c J_{curv} + w_y J_{dyn} + w_l J_{len} + w_k J_{knots} + w_o J_{obs}

Each term is normalised to be O(1) for a chord-length fit of a paper-like scenario. With the
curve ``C(u)`` sampled at ``S`` uniform parameters (trapezoidal weights ``w_s``, summing to 1),
``ds_s = w_s |C'(u_s)|`` the arc-length element, ``L = sum ds_s`` and ``L_raw`` the length of
the raw polyline:

* ``data``      ``mean_i |C(u_i) - p_i|^2 / sigma^2``: squared distance of each raw waypoint
  ``p_i`` to the curve at its own parameter ``u_i`` (an upper bound on the closest-point
  distance), ``sigma = data_scale_m``.
* ``curvature`` ``int kappa^2 ds / (kappa_ref^2 L_raw)`` with
  ``kappa = |C' x C''| / |C'|^3``.
* ``dynamics``  ``(1/L) int [relu(v/v_max - 1)^2 + relu(a/a_max - 1)^2
  + relu(kappa/kappa_max - 1)^2 + relu(1 - v/v_min)^2] ds``: the curve flown with
  ``t = u T``, ``T = L / v_cruise``,
  so ``v = |C'| / T`` and ``a = |C''| / T^2``.
* ``length``    ``L / L_raw``.
* ``knots``     ``mean_j log(h_j / mean h)^2`` over the knot spans ``h_j`` (0 for uniform knots;
  penalises clusters and holes alike).
* ``obstacle``  ``int (x^2 + x^4) ds / m + int (y^2 + y^4) ds / m`` with
  ``x = relu(b + m - d) / m`` (``d`` the exact clearance, ``b`` the buffer, ``m`` the margin)
  and ``y = relu(-d_bounds) / a`` (``d_bounds`` the gap to the nearest airspace wall,
  negative outside: minus the largest per-axis excess; ``a = airspace_scale_m``, 1 m): zero
  beyond ``b + m``, quadratic in the margin band and quartic (steep) once inside the buffer;
  steep at once outside the airspace.

A degree-1 spline (the raw polyline) has no second derivative: its curvature is the discrete
Menger curvature at the vertices, each vertex standing for half of its two segments, flown at
cruise speed with ``a = v_cruise^2 kappa``; its obstacle term is integrated along its segments
at the same ``S`` uniform parameters as any curve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from uav_spline_env.bspline import Spline, basis_matrices, batch_shapes, evaluate_batch

if TYPE_CHECKING:
    from uav_spline_env.problem import Problem

# Floor on |C'| in both kernels (parametric units, m per unit u): where a curve stops, the
# curvature of the turn it makes there grows without bound, and flooring the speed (not
# dividing 0 by 0) keeps J continuous into an exact stall, the same in the cost and its
# gradient.
_MIN_SPEED = 1e-9

__all__ = [
    "TERMS",
    "CostResult",
    "cost",
    "cost_and_gradient",
    "gradient_bases",
    "lower_bound",
    "menger_curvature",
]

#: Names of the terms of J, in the order of the solution file.
TERMS = ("data", "curvature", "dynamics", "length", "knots", "obstacle")


@dataclass(frozen=True)
class CostResult:
    """J and its terms for a batch of ``P`` splines.

    Attributes
    ----------
    total : ndarray, shape (P,)
        Weighted sum.
    terms : dict of str to ndarray, shape (P,)
        The unweighted normalised terms, keyed by :data:`TERMS`.
    samples : dict of str to ndarray, or None
        With ``cost(..., samples=True)``: what J saw at its samples, for observation features
        without evaluating again: ``points`` (P, S, 3) m, ``kappa`` (P, S) 1/m,
        ``clearance`` (P, S) m (exact below buffer + margin, larger values capped there
        or beyond), ``bounds`` (P, S) m (distance to the airspace's walls, negative outside),
        ``obstacle`` (P, S) each sample's share of the obstacle term (they sum to it),
        ``speed`` (P, S) m/s and ``acceleration`` (P, S) m/s^2 (flown at cruise speed over
        the curve's length, as the dynamics term has them), ``residual`` (P, W) m (waypoint
        distance to the curve at its parameter). Cubic splines only.
    """

    total: np.ndarray
    terms: dict[str, np.ndarray]
    samples: dict[str, np.ndarray] | None = None

    @property
    def ranked_total(self) -> np.ndarray:
        """``total`` with every non-finite J (a failed fit) as +inf, shape (P,): what the
        searches rank by, so that such a fit never wins."""
        return np.where(np.isfinite(self.total), self.total, np.inf)


def menger_curvature(points: np.ndarray) -> np.ndarray:
    """Discrete curvature ``4 area / (|a| |b| |c|)`` at the interior vertices of a polyline.

    Parameters
    ----------
    points : ndarray, shape (W, 3)

    Returns
    -------
    ndarray, shape (W,)
        1/m; 0 at the two end points and at repeated points.
    """
    p = np.asarray(points, dtype=float)
    k = np.zeros(len(p))
    if len(p) < 3:
        return k
    a = p[1:-1] - p[:-2]
    b = p[2:] - p[1:-1]
    c = p[2:] - p[:-2]
    cross = np.linalg.norm(np.cross(a, b), axis=1)
    den = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1) * np.linalg.norm(c, axis=1)
    k[1:-1] = np.divide(2.0 * cross, den, out=np.zeros_like(den), where=den > 1e-12)
    return k


def _terms_from_samples(
    problem: Problem,
    points: np.ndarray,
    ds: np.ndarray,
    kappa: np.ndarray,
    vel: np.ndarray,
    acc: np.ndarray,
    at_waypoints: np.ndarray,
    knots: np.ndarray,
    degree: int,
    samples: bool = False,
    along: tuple[np.ndarray, np.ndarray] | None = None,
) -> CostResult:
    """The term formulas, shared by cubic batches and polylines. Arrays are ``(P, S, ...)``.

    ``along`` = ``(points, ds)`` where the obstacle term is integrated instead of at
    ``points`` (a polyline: its curvature sits at its vertices, its clearance along its
    segments). The per-sample integrands are summed, and the terms normalised and weighted,
    by compiled kernels (:func:`_integrals`, :func:`_term_table`): for one spline, numpy's
    per-call overhead on ~40 small calls would cost ten times the arithmetic.
    """
    cfg = problem.cost_config
    m = cfg.clearance_margin_m
    P = ds.shape[0]
    points_o, ds_o = (points, ds) if along is None else along
    clearance = problem.band.distance(points_o)
    bounds = problem.scenario.bounds_distance(points_o)
    sums = np.empty((P, 4))
    # Each sample's share of the obstacle term, kept only when asked for.
    shares = np.empty(clearance.shape if samples else (P, 0))
    _integrals(
        ds,
        kappa,
        vel,
        acc,
        ds_o,
        clearance,
        bounds,
        problem.limit_scale,
        problem.scenario.buffer + m,
        1.0 / m,
        1.0 / cfg.airspace_scale_m,
        problem.curvature_norm,
        sums,
        shares,
    )
    sq_dev = np.empty(at_waypoints.shape[:2])
    table, total = np.empty((P, len(TERMS))), np.empty(P)
    _term_table(at_waypoints, problem.waypoints, sums, knots, degree,
                1.0 / (len(problem.waypoints) * cfg.data_scale_m**2), 1.0 / problem.raw_length_m,
                problem.weight_vector, sq_dev, table, total)
    terms = {name: table[:, i] for i, name in enumerate(TERMS)}
    extra = None
    if samples:
        extra = {
            "points": points,
            "kappa": kappa,
            "clearance": clearance,
            "bounds": bounds,
            "obstacle": shares,
            "speed": vel,
            "acceleration": acc,
            "residual": np.sqrt(sq_dev),
        }
    return CostResult(total=total, terms=terms, samples=extra)


@njit(cache=True, error_model="numpy")
def _term_table(at_waypoints, waypoints, sums, knots, degree, inv_data, inv_raw_length,
                weights, sq_dev, table, total):
    """J's normalised terms (:data:`TERMS` order) into ``table`` ``(P, 6)`` and J into
    ``total`` ``(P,)``; the squared waypoint deviations, m^2, into ``sq_dev`` ``(P, W)``.

    ``at_waypoints`` ``(P, W, 3)`` is each curve at the waypoints' parameters; ``sums``
    ``(P, 4)`` the normalised curvature, dynamics and obstacle terms and the length ``L``, m
    (:func:`_integrals`, or the gradient's kernel); ``knots`` ``(P, m)`` the full knot
    vectors; ``inv_data`` = ``1 / (W data_scale^2)``, ``inv_raw_length`` = ``1 / L_raw``.
    """
    P, W = sq_dev.shape
    n = knots.shape[1] - degree - 1
    spans = n - degree
    for p in range(P):
        sq = 0.0
        for w in range(W):
            dx = at_waypoints[p, w, 0] - waypoints[w, 0]
            dy = at_waypoints[p, w, 1] - waypoints[w, 1]
            dz = at_waypoints[p, w, 2] - waypoints[w, 2]
            sq_dev[p, w] = dx * dx + dy * dy + dz * dz
            sq += sq_dev[p, w]
        # Spans of a clamped vector on [0, 1] sum to 1, so their mean is 1 / (n - degree).
        k = 0.0
        for j in range(degree, n):
            r = math.log(max(knots[p, j + 1] - knots[p, j], 1e-12) * spans)
            k += r * r
        table[p, 0] = sq * inv_data
        table[p, 1] = sums[p, 0]
        table[p, 2] = sums[p, 1]
        table[p, 3] = sums[p, 3] * inv_raw_length
        table[p, 4] = k / spans
        table[p, 5] = sums[p, 2]
        t = 0.0
        for i in range(table.shape[1]):
            t += table[p, i] * weights[i]
        total[p] = t


@njit(cache=True, error_model="numpy")
def _kinematics(V, A, weights, v_cruise, ds, kappa, vel, acc):
    """Arc-length element, curvature, speed and acceleration at the first ``S`` samples.

    ``V``, ``A`` are ``(P, >= S, 3)``; the outputs ``(P, S)``. With ``T = L / v_cruise``:
    ``v = |C'| / T``, ``a = |C''| / T^2``, ``kappa = |C' x C''| / |C'|^3``.
    """
    P, S = ds.shape
    for p in range(P):
        L = 0.0
        for s in range(S):
            vx, vy, vz = V[p, s, 0], V[p, s, 1], V[p, s, 2]
            ax, ay, az = A[p, s, 0], A[p, s, 1], A[p, s, 2]
            vv = vx * vx + vy * vy + vz * vz
            va = vx * ax + vy * ay + vz * az
            aa = ax * ax + ay * ay + az * az
            sp = math.sqrt(vv)
            if sp < _MIN_SPEED:
                sp = _MIN_SPEED
                vv = sp * sp
            ds[p, s] = sp * weights[s]
            L += ds[p, s]
            kappa[p, s] = math.sqrt(max(vv * aa - va * va, 0.0)) / (vv * sp)
            vel[p, s] = sp
            acc[p, s] = math.sqrt(aa)
        inv_T = v_cruise / L
        for s in range(S):
            vel[p, s] *= inv_T
            acc[p, s] *= inv_T * inv_T


@njit(cache=True, error_model="numpy")
def _integrals(ds, kappa, vel, acc, ds_o, clearance, bounds, scale, reach, inv_m, inv_a,
               curvature_norm, out, shares):
    """The curvature, dynamics and obstacle terms, normalised, and the length ``L``: ``(P, 4)``.

    Curvature: ``int kappa^2 ds * curvature_norm``. Dynamics: ``relu(scale_i * value_i +
    offset_i)^2`` over the rows speed / v_max, acceleration / a_max, curvature / kappa_max
    (offset -1) and 1 - speed / v_min, integrated over ``ds`` and divided by ``L``.
    Obstacle: ``x^2 (1 + x^2)`` of the buffer-band depth ``relu(reach - d) / m`` plus the same
    of the airspace depth ``relu(-d_bounds) / a``, over its own samples (weights ``ds_o``,
    ``(P, S_o)``: a cubic's are the same, a polyline's lie along its segments), over ``m``;
    each sample's share of it into ``shares`` ``(P, S_o)``, unless that has no columns.
    """
    keep = shares.shape[1] > 0
    P, S = ds.shape
    for p in range(P):
        c, y, o, L = 0.0, 0.0, 0.0, 0.0
        for s in range(S):
            w = ds[p, s]
            L += w
            k, v = kappa[p, s], vel[p, s]
            c += k * k * w
            r0 = max(v * scale[0] - 1.0, 0.0)
            r1 = max(acc[p, s] * scale[1] - 1.0, 0.0)
            r2 = max(k * scale[2] - 1.0, 0.0)
            r3 = max(v * scale[3] + 1.0, 0.0)
            y += (r0 * r0 + r1 * r1 + r2 * r2 + r3 * r3) * w
        for s in range(ds_o.shape[1]):
            x = max(reach - clearance[p, s], 0.0) * inv_m
            b = max(-bounds[p, s], 0.0) * inv_a
            x, b = x * x, b * b
            share = (x * (1.0 + x) + b * (1.0 + b)) * ds_o[p, s]
            o += share
            if keep:
                shares[p, s] = share * inv_m
        out[p, 0] = c * curvature_norm
        out[p, 1] = y / max(L, 1e-9)
        out[p, 2] = o * inv_m
        out[p, 3] = L


def cost(
    problem: Problem,
    knots: np.ndarray,
    control_points: np.ndarray,
    degree: int = 3,
    samples: bool = False,
) -> CostResult:
    """J for one spline or a batch, in one vectorised pass.

    Parameters
    ----------
    problem : Problem
        Waypoints, scenario and :class:`~uav_spline_env.config.CostConfig`.
    knots : ndarray, shape (m,) or (P, m)
    control_points : ndarray, shape (n, 3) or (P, n, 3)
        A single knot vector (or control polygon) is shared by the other's batch.
    degree : int
    samples : bool
        Also return the per-sample quantities (:attr:`CostResult.samples`).

    Returns
    -------
    CostResult
        ``total`` and ``terms`` of shape ``(P,)`` (``(1,)`` for a single spline).
    """
    knots, c = batch_shapes(np.asarray(knots, dtype=float), np.asarray(control_points, dtype=float))
    if degree == 1:
        return _polyline_cost(problem, np.atleast_2d(knots), c.reshape((-1,) + c.shape[-2:]))
    # One pass over the cost samples and the waypoint parameters together.
    S = len(problem.sample_params)
    X, V, A = evaluate_batch(knots, c, problem.eval_params, degree, 2)
    if knots.ndim == 1:
        knots, X, V, A = knots[None], X[None], V[None], A[None]
    P = len(knots)
    ds, kappa, vel, acc = (np.empty((P, S)) for _ in range(4))
    _kinematics(
        V, A, problem.sample_weights, problem.cost_config.limits.v_cruise_mps, ds, kappa, vel, acc
    )
    return _terms_from_samples(
        problem, X[:, :S], ds, kappa, vel, acc, X[:, S:], knots, degree, samples
    )


def lower_bound(problem: Problem) -> float:
    """A lower bound of J over every curve from the problem's start to its goal.

    Every term is >= 0, and the exact length of a curve from the track's first waypoint
    ``p_1`` to its last ``p_W`` (where the pinned fit starts and ends) is at least
    ``|p_W - p_1|``, so ``J >= w_l |p_W - p_1| / L_raw``. J's ``L`` is a trapezoidal sum,
    though: with the default 256 samples it stays within about 1e-4 of the exact length for
    a chord-length fit, but a straight curve with clustered knots (an uneven speed) can
    score up to about 1 % below the bound, and with few samples more. It is reached only
    where the raw track is straight and clear of obstacles: a spline within a per cent of
    it has about that per cent left for any knot placement to gain.

    Returns
    -------
    float
        The bound (dimensionless, like J).
    """
    wp = problem.waypoints
    return float(problem.cost_config.weights.length * np.linalg.norm(wp[-1] - wp[0])
                 / problem.raw_length_m)


def _polyline_cost(problem: Problem, knots: np.ndarray, c: np.ndarray) -> CostResult:
    seg = np.linalg.norm(np.diff(c, axis=1), axis=-1)  # (P, n-1)
    ds = np.zeros(c.shape[:2])
    ds[:, :-1] += 0.5 * seg
    ds[:, 1:] += 0.5 * seg
    kappa = np.stack([menger_curvature(ci) for ci in c])
    v = problem.cost_config.limits.v_cruise_mps
    vel = np.full_like(ds, v)
    acc = v * v * kappa
    # The obstacle term along the segments, at the S uniform parameters every curve is
    # sampled at (the vertices alone, up to ~100 m apart, step over a 10 m margin band).
    lines = [Spline(kn, ci, 1) for kn, ci in zip(knots, c, strict=True)]
    X = np.stack([line(problem.sample_params) for line in lines])
    speed = np.stack([np.linalg.norm(line(problem.sample_params, 1), axis=-1) for line in lines])
    at_wp = np.stack([line(problem.params) for line in lines])
    along = (X, speed * problem.sample_weights)
    return _terms_from_samples(problem, c, ds, kappa, vel, acc, at_wp, knots, 1, along=along)


def cost_and_gradient(
    problem: Problem, knots: np.ndarray, control_points: np.ndarray, mats: list[np.ndarray]
) -> tuple[float, np.ndarray]:
    """J of one cubic spline and its exact gradient with respect to the control points.

    Parameters
    ----------
    problem : Problem
    knots : ndarray, shape (m,)
    control_points : ndarray, shape (n, 3)
    mats : list of ndarray
        ``[B_0, B_1, B_2]`` at ``problem.sample_params`` and ``B_w`` at ``problem.params``
        (from :func:`gradient_bases`), fixed while the knots are fixed.

    Returns
    -------
    J : float
        Equal to ``cost(problem, knots, control_points).total[0]``.
    grad : ndarray, shape (n, 3)
        ``dJ / dc``, including the rows of the end points (callers that pin them ignore those).
    """
    cfg = problem.cost_config
    lim = cfg.limits
    w = cfg.weights
    B0, B1, B2, Bw = mats
    c = np.asarray(control_points, dtype=float)
    X, V, A, Xw = B0 @ c, B1 @ c, B2 @ c, Bw @ c
    d, grad_d = problem.band.distance_and_gradient(X)
    gap, wall = problem.scenario.nearest_wall(X)
    gX, gV, gA = np.zeros_like(X), np.zeros_like(V), np.zeros_like(A)
    # (curvature, dynamics, obstacle, L); weights, limits and scales in the order the kernel
    # reads them.
    sums = np.empty(4)
    _sample_terms_and_gradient(
        X,
        V,
        A,
        problem.sample_weights,
        d,
        grad_d,
        gap,
        wall,
        (w.curvature, w.dynamics, w.obstacle, w.length),
        (lim.v_cruise_mps, lim.v_max_mps, lim.v_min_mps, lim.a_max_mps2, lim.kappa_max_per_m),
        (
            cfg.clearance_margin_m,
            problem.scenario.buffer,
            cfg.airspace_scale_m,
            problem.raw_length_m,
            problem.curvature_norm,
        ),
        sums,
        gX,
        gV,
        gA,
    )
    dev = Xw - problem.waypoints
    gXw = w.data * 2.0 * dev / (len(dev) * cfg.data_scale_m**2)
    total = np.empty(1)
    _term_table(Xw[None], problem.waypoints, sums[None],
                np.ascontiguousarray(knots, dtype=float)[None], problem.degree,
                1.0 / (len(dev) * cfg.data_scale_m**2), 1.0 / problem.raw_length_m,
                problem.weight_vector, np.empty((1, len(dev))), np.empty((1, len(TERMS))),
                total)
    grad = B0.T @ gX + B1.T @ gV + B2.T @ gA + Bw.T @ gXw
    return float(total[0]), grad


@njit(cache=True, error_model="numpy")
def _sample_terms_and_gradient(X, V, A, ws, d, grad_d, gap, wall, wt, lim, k, sums, gX, gV,
                               gA):
    """Curvature, dynamics and obstacle terms of one spline and their gradients with respect
    to the samples ``X``, ``V = C'``, ``A = C''`` (added into ``gX``, ``gV``, ``gA``).

    ``gap``, ``wall``: :meth:`~uav_spline_env.world.Scenario.nearest_wall` of ``X``.
    ``wt`` = (w_curvature, w_dynamics, w_obstacle, w_length); ``lim`` = (v_cruise, v_max, v_min,
    a_max, kappa_max); ``k`` = (margin, buffer, airspace scale, raw length, curvature
    normaliser). ``sums`` receives (curvature, dynamics, obstacle, L). The formulas are those
    of :func:`cost`, differentiated by hand; the length's share of the gradient (through
    ``L`` in ``ds``, ``v`` and ``a``) is added in a last pass, once the dynamics total is known.
    """
    wc, wd, wo, wl = wt[0], wt[1], wt[2], wt[3]
    vc, vmax, vmin, amax, kmax = lim[0], lim[1], lim[2], lim[3], lim[4]
    m, b, air, Lr, cs = k[0], k[1], k[2], k[3], k[4]
    S = X.shape[0]
    speed = np.empty(S)
    L = 0.0
    for s in range(S):
        vv = V[s, 0] * V[s, 0] + V[s, 1] * V[s, 1] + V[s, 2] * V[s, 2]
        speed[s] = max(math.sqrt(vv), _MIN_SPEED)
        L += ws[s] * speed[s]
    curvature, dynamics, obstacle, gl = 0.0, 0.0, 0.0, 0.0
    for s in range(S):
        v0, v1, v2 = V[s, 0], V[s, 1], V[s, 2]
        a0, a1, a2 = A[s, 0], A[s, 1], A[s, 2]
        sp = speed[s]
        ds = ws[s] * sp
        va = v0 * a0 + v1 * a1 + v2 * a2
        aa = a0 * a0 + a1 * a1 + a2 * a2
        an = max(math.sqrt(aa), 1e-12)
        sp2 = sp * sp
        sp3 = sp2 * sp
        h = max(sp2 * aa - va * va, 0.0)
        rh = math.sqrt(h)
        kappa = rh / sp3
        inv = 1.0 / (2.0 * rh * sp3) if rh > 1e-12 else 0.0
        # curvature: sum ws h / sp^5 * cs
        q = cs * ws[s] / (sp2 * sp3)
        curvature += q * h
        # dynamics
        vel = sp * vc / L
        acc = an * vc * vc / (L * L)
        r1 = max(vel / vmax - 1.0, 0.0)
        r2 = max(acc / amax - 1.0, 0.0)
        r3 = max(kappa / kmax - 1.0, 0.0)
        r4 = max(1.0 - vel / vmin, 0.0)
        f = r1 * r1 + r2 * r2 + r3 * r3 + r4 * r4
        e = ds / L
        dynamics += e * f
        dvel = 2.0 * r1 / vmax - 2.0 * r4 / vmin
        gl += e * (dvel * (-vel / L) + 2.0 * r2 * (-2.0 * acc / L) / amax)
        # obstacle band and airspace
        x = max(b + m - d[s], 0.0) / m
        db, jmin = gap[s], wall[s]
        y = max(-db, 0.0) / air
        pen = x * x * (1.0 + x * x) + y * y * (1.0 + y * y)
        obstacle += pen * ds / m
        dpen_x = (2.0 * x + 4.0 * x * x * x) * (-1.0 / m)
        dpen_y = (2.0 * y + 4.0 * y * y * y) * (-1.0 / air)
        cx = wo * ds / m
        for i in range(3):
            gX[s, i] += cx * dpen_x * grad_d[s, i]
        gX[s, jmin % 3] += cx * dpen_y * (1.0 if jmin < 3 else -1.0)
        # Gradients through V and A: kappa via h, speed via unit V.
        cu = wd * (ws[s] * f / L + e * dvel * vc / L) + wo * ws[s] * pen / m
        ck = wd * e * 2.0 * r3 / kmax
        ca = wd * e * 2.0 * r2 * vc * vc / (L * L * amax) / an
        for i in range(3):
            vi, ai = V[s, i], A[s, i]
            dh_dv = 2.0 * aa * vi - 2.0 * va * ai
            dh_da = 2.0 * sp2 * ai - 2.0 * va * vi
            dk_dv = dh_dv * inv - 3.0 * (kappa / sp2) * vi
            dk_da = dh_da * inv
            gV[s, i] += wc * q * (dh_dv - 5.0 * (h / sp2) * vi) + cu * vi / sp + ck * dk_dv
            gA[s, i] += wc * q * dh_da + ca * ai + ck * dk_da
    # L enters through ds = ws |V|: length, and dynamics through e, v and a.
    gL = wl / Lr + wd * (-dynamics / L + gl)
    for s in range(S):
        for i in range(3):
            gV[s, i] += gL * ws[s] * V[s, i] / speed[s]
    sums[0], sums[1], sums[2], sums[3] = curvature, dynamics, obstacle, L


def gradient_bases(problem: Problem, knots: np.ndarray, degree: int = 3) -> list[np.ndarray]:
    """``[B_0, B_1, B_2, B_w]`` for :func:`cost_and_gradient` with fixed ``knots``."""
    B0, B1, B2 = basis_matrices(knots, problem.sample_params, degree, 2)
    Bw = basis_matrices(knots, problem.params, degree, 0)[0]
    return [B0, B1, B2, Bw]

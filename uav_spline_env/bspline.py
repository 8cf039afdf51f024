"""Clamped B-splines on [0, 1]: batched basis matrices, pinned least-squares fits, knot rules.

A spline is ``(knots, control_points, degree)`` exactly as :class:`scipy.interpolate.BSpline`
takes it: ``knots`` has ``n + degree + 1`` entries with ``degree + 1`` zeros at the start and
``degree + 1`` ones at the end, ``control_points`` is ``(n, 3)``. The *interior* knots are the
``n - degree - 1`` entries strictly between.

Everything here is batched: a leading axis ``P`` of knot vectors (a GA population, a vector of
envs) is evaluated in one call. Basis values come from the Cox-de Boor triangle restricted to
the active span and derivative bases from its lower-degree levels (the derivative recurrence),
so ``C^(d)(u) = B_d(u) @ c`` with dense ``B_d`` matrices that the cost's gradient reuses. Curves
are evaluated from per-span Taylor coefficients by a compiled kernel (:func:`evaluate_batch`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.interpolate import BSpline

__all__ = [
    "Spline",
    "basis_matrices",
    "batch_shapes",
    "chord_knots",
    "clamp",
    "evaluate_batch",
    "fit_control_points",
    "min_knot_gap",
    "parameterize",
    "repair_knots",
    "rescale_gaps",
    "uniform_knots",
    "warp_knots",
]

#: Relative weight of the second-difference regulariser in :func:`fit_control_points`; scaled
#: by the mean diagonal of ``B^T B`` so it is dimensionless. Small enough to move a well-posed
#: fit's curve by ~2 mm (control points by ~5 mm; chord knots, paper-like scenarios), large
#: enough that coincident knots or few waypoints never make it singular.
DEFAULT_REGULARIZATION = 1e-6


@dataclass(frozen=True, eq=False)
class Spline:
    """A clamped B-spline curve in 3D.

    Parameters
    ----------
    knots : ndarray, shape (n + degree + 1,)
        Non-decreasing, clamped, on [0, 1].
    control_points : ndarray, shape (n, 3)
        Control points, m.
    degree : int
        Polynomial degree (3 for the cubic splines of the paper, 1 for a polyline).
    """

    knots: np.ndarray
    control_points: np.ndarray
    degree: int = 3

    def __post_init__(self) -> None:
        object.__setattr__(self, "knots", np.asarray(self.knots, dtype=float))
        object.__setattr__(self, "control_points", np.asarray(self.control_points, dtype=float))
        t, c, k = self.knots, self.control_points, self.degree
        if not isinstance(k, (int, np.integer)) or isinstance(k, bool) or k < 1:
            raise ValueError(f"degree: must be an integer >= 1, got {k!r}")
        if c.ndim != 2 or c.shape[1] != 3 or len(c) < k + 1:
            raise ValueError(
                f"control_points: must be (n, 3) with n >= degree + 1 = {k + 1}, got {c.shape}"
            )
        n = len(c)
        if t.ndim != 1 or len(t) != n + k + 1:
            raise ValueError(
                f"knots: {t.shape} for {n} control points of degree {k}; expected "
                f"({n + k + 1},)"
            )
        _check_knots(t, k)
        if not np.isfinite(c).all():
            i = int(np.flatnonzero(~np.isfinite(c).all(axis=1))[0])
            raise ValueError(f"control_points[{i}]: must be finite, got {c[i].tolist()}")

    @property
    def n_control(self) -> int:
        """Number of control points ``n``."""
        return len(self.control_points)

    @property
    def interior_knots(self) -> np.ndarray:
        """The knots strictly inside the clamped ends, shape ``(n - degree - 1,)``."""
        k = self.degree
        return self.knots[k + 1 : len(self.knots) - k - 1]

    def __call__(self, u: float | np.ndarray, nu: int = 0) -> np.ndarray:
        """Evaluate the ``nu``-th derivative at parameters ``u``, as scipy's ``BSpline`` does.

        Parameters
        ----------
        u : float or ndarray, any shape
            Parameters; outside [0, 1] the end polynomials are extended.
        nu : int
            Derivative order, >= 0.

        Returns
        -------
        ndarray, shape ``u.shape + (3,)``
            m (per unit of ``u`` to the ``nu`` for derivatives).
        """
        if not isinstance(nu, (int, np.integer)) or isinstance(nu, bool) or nu < 0:
            raise ValueError(f"nu: must be an integer >= 0, got {nu!r}")
        u = np.asarray(u, dtype=float)
        flat = u.reshape(-1)
        if nu > self.degree:
            out = np.zeros((len(flat), 3))
        else:
            out = basis_matrices(self.knots, flat, self.degree, nu)[nu] @ self.control_points
        return out.reshape(u.shape + (3,))

    def to_scipy(self) -> BSpline:
        """The same curve as a :class:`scipy.interpolate.BSpline`."""
        return BSpline(self.knots, self.control_points, self.degree)


def _check_knots(t: np.ndarray, k: int) -> None:
    """Refuse a knot vector that is not clamped on [0, 1] or is not non-decreasing."""
    bad = np.flatnonzero(~np.isfinite(t))
    if len(bad):
        raise ValueError(f"knots[{bad[0]}]: must be finite, got {t[bad[0]]}")
    n = len(t) - k - 1
    if np.any(t[: k + 1] != 0.0) or np.any(t[n:] != 1.0):
        raise ValueError(
            f"knots: must start with {k + 1} zeros and end with {k + 1} ones (clamped on "
            f"[0, 1]), got {t[: k + 1].tolist()} ... {t[n:].tolist()}"
        )
    down = np.flatnonzero(np.diff(t) < 0.0)
    if len(down):
        i = down[0] + 1
        raise ValueError(f"knots[{i}]: {t[i]} is below knots[{i - 1}] = {t[i - 1]} "
                         "(knots must be non-decreasing)")
    # An interior knot at an end, or repeated more than k times, splits or breaks the curve.
    inner = t[k + 1 : n]
    if len(inner) and (inner[0] <= 0.0 or inner[-1] >= 1.0):
        raise ValueError(f"knots: interior knots must lie strictly inside (0, 1), got "
                         f"{inner[0]} ... {inner[-1]}")
    if len(inner) > k:
        run = np.flatnonzero(inner[k:] == inner[:-k])
        if len(run):
            raise ValueError(f"knots[{k + 1 + run[0]}]: {inner[run[0]]} repeated more than "
                             f"degree = {k} times")


def clamp(interior: np.ndarray, degree: int = 3) -> np.ndarray:
    """Full clamped knot vector(s) from interior knots: ``(..., q) -> (..., q + 2 degree + 2)``."""
    interior = np.asarray(interior, dtype=float)
    q = interior.shape[-1]
    out = np.empty(interior.shape[:-1] + (q + 2 * degree + 2,))
    out[..., : degree + 1] = 0.0
    out[..., degree + 1 : degree + 1 + q] = interior
    out[..., degree + 1 + q :] = 1.0
    return out


def _spans(knots: np.ndarray, u: np.ndarray, degree: int) -> np.ndarray:
    """Index ``s`` with ``knots[s] <= u < knots[s+1]`` (last span closed), ``(P, N)``.

    ``knots`` is ``(P, m)``, ``u`` is ``(N,)`` or ``(P, N)``.
    """
    P, m = knots.shape
    n = m - degree - 1
    # One searchsorted for all rows: shift row p's knots and parameters by 2p (all lie in [0, 1]).
    shift = 2.0 * np.arange(P)[:, None]
    s = np.searchsorted((knots + shift).ravel(), (u + shift).ravel(), side="right")
    s = s.reshape(P, -1) - 1 - m * np.arange(P)[:, None]
    return np.minimum(np.maximum(s, degree), n - 1)


def basis_matrices(
    knots: np.ndarray, u: np.ndarray, degree: int = 3, max_derivative: int = 0
) -> list[np.ndarray]:
    """Dense basis matrices and their derivatives, for one or many knot vectors.

    Parameters
    ----------
    knots : ndarray, shape (m,) or (P, m)
        Clamped knot vector(s) with strictly increasing interior knots.
    u : ndarray, shape (N,) or (P, N)
        Parameters in [0, 1], shared by all knot vectors or one row each.
    degree : int
    max_derivative : int
        Highest derivative wanted (0 to ``degree``).

    Returns
    -------
    list of ndarray
        ``[B_0, ..., B_max_derivative]``, each ``(N, n)`` (or ``(P, N, n)`` for batched
        knots), with ``n = m - degree - 1``, such that ``C^(d)(u) = B_d @ control_points``.
    """
    knots = np.asarray(knots, dtype=float)
    u = np.asarray(u, dtype=float)
    single = knots.ndim == 1
    t = knots[None] if single else knots
    P, m = t.shape
    u = np.broadcast_to(u, (P, u.shape[-1]))
    N = u.shape[1]
    k = degree
    s = _spans(t, u, k)
    # Knot gathers t[s + j] for j = 1-k .. k, shared by the values and every derivative.
    base = s + m * np.arange(P)[:, None]
    flat_t = t.ravel()
    # s + j stays inside [1, m - 1] because s is clipped to [k, n - 1] and m = n + k + 1.
    tk = {j: flat_t[base + j] for j in range(1 - k, k + 1)}
    left = [None] + [u - tk[1 - j] for j in range(1, k + 1)]
    right = [None] + [tk[j] - u for j in range(1, k + 1)]
    vals = [np.ones((P, N))]
    levels = [vals]
    for j in range(1, k + 1):
        new = []
        saved = np.zeros((P, N))
        for r in range(j):
            temp = vals[r] / (right[r + 1] + left[j - r])
            new.append(saved + right[r + 1] * temp)
            saved = left[j - r] * temp
        new.append(saved)
        vals = new
        levels.append(vals)
    # Local derivatives: D^d N_{i,p} = p (D^{d-1} N_{i,p-1} / (t_{i+p} - t_i)
    #                                    - D^{d-1} N_{i+1,p-1} / (t_{i+p+1} - t_{i+1})),
    # where at level p the local index r stands for i = s - p + r.
    memo: dict[tuple[int, int], list[np.ndarray]] = {}

    def ders(p: int, d: int) -> list[np.ndarray]:
        if d == 0:
            return levels[p]
        if (p, d) not in memo:
            low = ders(p - 1, d - 1)
            out = []
            for r in range(p + 1):
                acc = np.zeros((P, N))
                if r >= 1:  # N_{i,p-1}, support [t_{s-p+r}, t_{s+r}]
                    den = tk[r] - tk[r - p]
                    acc += p * np.divide(low[r - 1], den, out=np.zeros((P, N)), where=den > 0)
                if r <= p - 1:  # N_{i+1,p-1}, support [t_{s-p+r+1}, t_{s+r+1}]
                    den = tk[r + 1] - tk[r - p + 1]
                    acc -= p * np.divide(low[r], den, out=np.zeros((P, N)), where=den > 0)
                out.append(acc)
            memo[(p, d)] = out
        return memo[(p, d)]

    n = m - k - 1
    flat = ((np.arange(P)[:, None] * N + np.arange(N)[None, :]) * n + (s - k)).ravel()
    mats = []
    for d in range(max_derivative + 1):
        out = np.zeros(P * N * n)
        for r, v in enumerate(ders(k, d)):
            out[flat + r] = v.ravel()
        mats.append(out.reshape(P, N, n))
    return [b[0] for b in mats] if single else mats


def batch_shapes(knots: np.ndarray, control_points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``knots`` and ``control_points`` with a shared one repeated to the other's batch.

    ``(m,)`` with ``(n, 3)`` stays single; ``(m,)`` with ``(P, n, 3)`` gives ``(P, m)`` and
    ``(P, m)`` with ``(n, 3)`` gives ``(P, n, 3)`` (read-only broadcast views).
    """
    if knots.ndim == 1 and control_points.ndim == 3:
        knots = np.broadcast_to(knots, (len(control_points), len(knots)))
    elif knots.ndim == 2 and control_points.ndim == 2:
        control_points = np.broadcast_to(control_points, (len(knots), *control_points.shape))
    return knots, control_points


def evaluate_batch(
    knots: np.ndarray,
    control_points: np.ndarray,
    u: np.ndarray,
    degree: int = 3,
    max_derivative: int = 2,
) -> list[np.ndarray]:
    """Curve points and derivatives for one spline or a batch of splines.

    Parameters
    ----------
    knots : ndarray, shape (m,) or (P, m)
    control_points : ndarray, shape (n, 3) or (P, n, 3)
        One knot vector with a batch of control points (or the reverse) is shared by the
        batch.
    u : ndarray, shape (S,)
        Parameters in [0, 1], shared by the batch.
    degree : int
    max_derivative : int
        Highest derivative wanted (at most ``degree``).

    Returns
    -------
    list of ndarray
        ``[C, C', ..., C^(max_derivative)]`` at ``u``, each ``(S, 3)`` or ``(P, S, 3)``.

    Notes
    -----
    Each spline is converted to piecewise-polynomial form per span,
    ``C(u) = sum_j a_j (u - t_s)^j`` with ``a_j = C^(j)(t_s) / j!`` at the span starts only
    (the derivative form of the Cox-de Boor triangle, Piegl & Tiller A2.3), and evaluated by
    Horner's rule, in one compiled pass. Parameters are best sorted (two sorted runs, like the
    cost's samples followed by the waypoint parameters, cost one extra search).
    """
    knots = np.asarray(knots, dtype=float)
    c = np.asarray(control_points, dtype=float)
    u = np.ascontiguousarray(u, dtype=float)
    if not 0 <= max_derivative <= degree:
        raise ValueError(f"max_derivative must be in [0, {degree}], got {max_derivative}")
    if c.shape[-1] != 3 or c.ndim not in (2, 3) or knots.ndim not in (1, 2):
        raise ValueError(
            f"knots (m,) or (P, m) and control_points (n, 3) or (P, n, 3), got {knots.shape} "
            f"and {c.shape}"
        )
    knots, c = batch_shapes(knots, c)
    single = knots.ndim == 1
    t = np.ascontiguousarray(knots[None] if single else knots)
    c = np.ascontiguousarray(c[None] if single else c)
    out = np.empty((max_derivative + 1, len(t), len(u), 3))
    _evaluate(t, c, u, degree, max_derivative, out)
    return [o[0] for o in out] if single else list(out)


# Compiled: per spline, ~(n - k) span conversions and a short Horner per point; numpy would
# need dozens of calls per derivative, whose overhead dominates for one spline.


@njit(cache=True, error_model="numpy")
def _derivative_basis(t, s, x, k, nd, left, right, ndu, a, ders):
    """``ders[d, r]``: d-th derivative of the ``r``-th basis function of span ``s`` at ``x``."""
    ndu[0, 0] = 1.0
    for j in range(1, k + 1):
        left[j] = x - t[s + 1 - j]
        right[j] = t[s + j] - x
        saved = 0.0
        for r in range(j):
            ndu[j, r] = right[r + 1] + left[j - r]  # knot differences (lower triangle)
            temp = ndu[r, j - 1] / ndu[j, r]
            ndu[r, j] = saved + right[r + 1] * temp  # basis values (upper triangle)
            saved = left[j - r] * temp
        ndu[j, j] = saved
    for j in range(k + 1):
        ders[0, j] = ndu[j, k]
    for r in range(k + 1):
        s1, s2 = 0, 1
        a[0, 0] = 1.0
        for d in range(1, nd + 1):
            acc = 0.0
            rk, pk = r - d, k - d
            if r >= d:
                a[s2, 0] = a[s1, 0] / ndu[pk + 1, rk]
                acc = a[s2, 0] * ndu[rk, pk]
            j1 = 1 if rk >= -1 else -rk
            j2 = d - 1 if r - 1 <= pk else k - r
            for j in range(j1, j2 + 1):
                a[s2, j] = (a[s1, j] - a[s1, j - 1]) / ndu[pk + 1, rk + j]
                acc += a[s2, j] * ndu[rk + j, pk]
            if r <= pk:
                a[s2, d] = -a[s1, d - 1] / ndu[pk + 1, r]
                acc += a[s2, d] * ndu[r, pk]
            ders[d, r] = acc
            s1, s2 = s2, s1
    fac = k
    for d in range(1, nd + 1):
        for j in range(k + 1):
            ders[d, j] *= fac
        fac *= k - d


@njit(cache=True, error_model="numpy")
def _evaluate(t, c, u, k, nd, out):
    P, m = t.shape
    n = m - k - 1
    left, right = np.empty(k + 1), np.empty(k + 1)
    ndu, a, ders = np.empty((k + 1, k + 1)), np.empty((2, k + 1)), np.empty((k + 1, k + 1))
    # coef[s, d, j]: coefficient of tau^(j - d) in the d-th derivative on span s, that is
    # C^(j)(t_s) / (j - d)!.
    coef = np.zeros((n - k, nd + 1, k + 1, 3))
    fact = np.ones(k + 1)
    for j in range(2, k + 1):
        fact[j] = fact[j - 1] * j
    for p in range(P):
        tp = t[p]
        for s in range(k, n):
            if tp[s + 1] <= tp[s]:
                continue  # an empty span: no parameter falls in it
            _derivative_basis(tp, s, tp[s], k, k, left, right, ndu, a, ders)
            for j in range(k + 1):
                for e in range(3):
                    acc = 0.0
                    for r in range(k + 1):
                        acc += ders[j, r] * c[p, s - k + r, e]
                    for d in range(min(j, nd) + 1):
                        coef[s - k, d, j, e] = acc / fact[j - d]
        s = k
        for i in range(u.shape[0]):
            x = u[i]
            if x < tp[s]:
                s = k
            while s < n - 1 and tp[s + 1] <= x:
                s += 1
            tau = x - tp[s]
            cs = s - k
            for d in range(nd + 1):
                # Horner, the three coordinates interleaved (independent chains).
                a0, a1, a2 = coef[cs, d, k, 0], coef[cs, d, k, 1], coef[cs, d, k, 2]
                for j in range(k - 1, d - 1, -1):
                    a0 = a0 * tau + coef[cs, d, j, 0]
                    a1 = a1 * tau + coef[cs, d, j, 1]
                    a2 = a2 * tau + coef[cs, d, j, 2]
                out[d, p, i, 0] = a0
                out[d, p, i, 1] = a1
                out[d, p, i, 2] = a2


def parameterize(points: np.ndarray, method: str = "chord") -> np.ndarray:
    """Parameters ``u`` in [0, 1] for waypoints, shape ``(W, 3) -> (W,)``.

    ``"chord"`` (cumulative chord length), ``"centripetal"`` (square root of chord lengths,
    Lee 1989) or ``"uniform"``.
    """
    points = np.asarray(points, dtype=float)
    W = len(points)
    if method == "uniform":
        return np.linspace(0.0, 1.0, W)
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    if method == "centripetal":
        seg = np.sqrt(seg)
    elif method != "chord":
        raise ValueError(f"unknown parameterization {method!r}; use chord, centripetal, uniform")
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] <= 0:
        return np.linspace(0.0, 1.0, W)
    return cum / cum[-1]


def min_knot_gap(n_interior: int, fraction: float = 0.1) -> float:
    """Smallest allowed knot span: ``fraction`` of the uniform span ``1 / (n_interior + 1)``."""
    return fraction / (n_interior + 1)


def repair_knots(interior: np.ndarray, min_gap: float) -> np.ndarray:
    """Sort interior knots and enforce a minimum spacing, inside (0, 1).

    Parameters
    ----------
    interior : ndarray, shape (..., q)
        Candidate interior knots, any order, any values (clipped).
    min_gap : float
        Minimum distance between consecutive knots and to 0 and 1; must be < 1 / (q + 1).

    Returns
    -------
    ndarray, shape (..., q)
        Strictly increasing knots with every gap (including to 0 and 1) >= ``min_gap``.
        Already-valid vectors come back unchanged up to rounding (~1e-16).
    """
    x = np.sort(np.asarray(interior, dtype=float), axis=-1)
    q = x.shape[-1]
    if q == 0:
        return x
    if min_gap * (q + 1) >= 1.0:
        raise ValueError(f"min_gap {min_gap} too large for {q} interior knots")
    # Shift out the required gaps, make monotone and clamp, then shift back. (NaN sorts last
    # and is clamped to the top; np.clip is avoided because it is slow on small arrays.)
    offs = min_gap * _ARANGE[1 : q + 1] if q < len(_ARANGE) else min_gap * np.arange(1, q + 1)
    w = np.fmax.accumulate(x - offs, axis=-1)
    w = np.fmin(np.fmax(w, 0.0), 1.0 - (q + 1) * min_gap)
    return w + offs


_ARANGE = np.arange(257, dtype=float)


def rescale_gaps(gaps: np.ndarray, scale: np.ndarray, min_gap: float) -> np.ndarray:
    """Interior knots whose spans are ``gaps * scale``, renormalised to sum 1 and repaired.

    The same knots as ``repair_knots(cumsum(g / g.sum())[:-1], min_gap)`` with
    ``g = gaps * scale`` (bit for bit), in one compiled pass: a knot-placement action is
    mapped once per env step and once per batch of a learned solver's draws, where numpy's
    dozen small calls cost several times the arithmetic.

    Parameters
    ----------
    gaps : ndarray, shape (q + 1,)
        Positive spans of a base knot vector on [0, 1] (including those to 0 and 1).
    scale : ndarray, shape (P, q + 1)
        Positive factors per span.
    min_gap : float
        As :func:`repair_knots`; must be < 1 / (q + 1).

    Returns
    -------
    ndarray, shape (P, q)
    """
    gaps = np.ascontiguousarray(gaps, dtype=float)
    scale = np.ascontiguousarray(scale, dtype=float)
    q = len(gaps) - 1
    if scale.ndim != 2 or scale.shape[1] != q + 1:
        raise ValueError(f"scale must be (P, {q + 1}), got {scale.shape}")
    if q > 0 and min_gap * (q + 1) >= 1.0:
        raise ValueError(f"min_gap {min_gap} too large for {q} interior knots")
    out = np.empty((len(scale), q))
    _rescale_gaps(gaps, scale, float(min_gap), out)
    return out


def warp_knots(
    interior: np.ndarray, density: np.ndarray, widths: np.ndarray, gains: np.ndarray
) -> np.ndarray:
    """Interior knots moved towards where a density on [0, 1] lies, for every width and gain.

    The knots of row ``(w, g)`` are the quantiles ``i / (q + 1)``, ``i = 1..q``, of
    ``(G + g B) / (1 + g)``, where ``G`` is the distribution whose quantiles are the given
    knots (uniform within each span, so gain 0 returns them up to rounding) and ``B`` that
    of ``density`` smoothed by a Gaussian of standard deviation ``w / (q + 1)`` (``w`` in
    mean spans; cut off at 3 standard deviations and at 0 and 1, not renormalised, so mass
    near an end weighs less; a trapezoidal distribution, linear between the samples): the
    higher the gain, the more knots gather where the density is, while the rest keep their
    order and relative spacing.

    Parameters
    ----------
    interior : ndarray, shape (q,)
        Non-decreasing interior knots in [0, 1].
    density : ndarray, shape (S,)
        Finite non-negative weights at ``S >= 2`` uniform parameters ``linspace(0, 1, S)``,
        not all 0; only their shape matters.
    widths, gains : ndarray, shape (W,) and (G,)
        Smoothing widths, in mean knot spans (> 0), and gains (finite, >= 0).

    Returns
    -------
    ndarray, shape (W * G, q)
        Non-decreasing knots in [0, 1], widths outermost; not repaired
        (:func:`repair_knots`).
    """
    # Fresh writable copies: numba compiles read-only arrays as another signature, which
    # `warm_up` would not have loaded. The density is scaled to a maximum of 1, so that
    # its smoothing neither overflows nor underflows.
    interior = np.array(interior, dtype=float)
    density = np.array(density, dtype=float)
    widths = np.array(np.atleast_1d(widths), dtype=float)
    gains = np.array(np.atleast_1d(gains), dtype=float)
    if interior.ndim != 1 or not (
        (interior >= 0).all() and (interior <= 1).all() and (np.diff(interior) >= 0).all()
    ):
        raise ValueError("interior must be (q,) non-decreasing knots in [0, 1]")
    if (density.ndim != 1 or len(density) < 2 or not np.isfinite(density).all()
            or not (density >= 0).all() or not density.any()):
        raise ValueError("density must be (S >= 2,) finite, non-negative and not all 0")
    if not ((widths > 0).all() and np.isfinite(gains).all() and (gains >= 0).all()):
        raise ValueError(f"widths must be > 0 and gains finite and >= 0, got {widths} and "
                         f"{gains}")
    density /= density.max()
    out = np.empty((len(widths) * len(gains), len(interior)))
    _warp_knots(interior, density, widths, gains, out)
    return out


@njit(cache=True, error_model="numpy")
def _warp_knots(interior, density, widths, gains, out):
    S, q = len(density), len(interior)
    du = 1.0 / (S - 1)
    # Breakpoints: the samples and the knots, merged. Between two, both distributions are
    # linear (G exactly, B as sampled), so the quantiles are exact and gain 0 gives the knots.
    x = np.empty(S + q)
    G = np.empty(S + q)
    at = np.empty(S + q)  # position in samples, for interpolating B
    j, n = 0, 0
    for s in range(S):
        u = s * du
        while j < q and interior[j] <= u:
            x[n], G[n], at[n] = interior[j], (j + 1) / (q + 1), interior[j] / du
            j += 1
            n += 1
        lo = 0.0 if j == 0 else interior[j - 1]
        hi = 1.0 if j == q else interior[j]
        x[n], G[n], at[n] = u, (j + (u - lo) / max(hi - lo, 1e-300)) / (q + 1), s
        n += 1
    bump, B = np.zeros(S), np.empty(S)
    Bx = np.empty(S + q)
    row = 0
    for wi in range(len(widths)):
        w = widths[wi] / (q + 1)
        half = int(math.ceil(3.0 * w / du))
        kern = np.empty(2 * half + 1)
        for k in range(-half, half + 1):
            kern[k + half] = math.exp(-0.5 * (k * du / w) ** 2)
        bump[:] = 0.0
        for s in range(S):  # scattered: the density is mostly 0
            if density[s] > 0.0:
                for k in range(max(-half, -s), min(half, S - 1 - s) + 1):
                    bump[s + k] += density[s] * kern[k + half]
        B[0] = 0.0
        for s in range(1, S):
            B[s] = B[s - 1] + bump[s] + bump[s - 1]
        total = B[S - 1]
        for s in range(S):
            B[s] /= total
        for m in range(S + q):
            k = min(int(at[m]), S - 2)
            Bx[m] = B[k] + (at[m] - k) * (B[k + 1] - B[k])
        for gi in range(len(gains)):
            g = gains[gi]
            m = 0
            for i in range(1, q + 1):
                level = i / (q + 1)
                while m < S + q - 2 and (G[m + 1] + g * Bx[m + 1]) / (1.0 + g) < level:
                    m += 1
                f0 = (G[m] + g * Bx[m]) / (1.0 + g)
                f1 = (G[m + 1] + g * Bx[m + 1]) / (1.0 + g)
                frac = min(max((level - f0) / (f1 - f0), 0.0), 1.0) if f1 > f0 else 0.0
                out[row, i - 1] = x[m] + frac * (x[m + 1] - x[m])
            row += 1


@njit(cache=True, error_model="numpy")
def _pairwise_sum(x):
    """``x.sum()`` exactly as numpy adds a contiguous row: unrolled by 8 up to 128 values,
    halved (at a multiple of 8) above."""
    n = len(x)
    if n < 8:
        res = 0.0
        for i in range(n):
            res += x[i]
        return res
    if n > 128:
        half = n // 2
        half -= half % 8
        return _pairwise_sum(x[:half]) + _pairwise_sum(x[half:])
    r = x[:8].copy()
    i = 8
    while i < n - n % 8:
        for j in range(8):
            r[j] += x[i + j]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += x[i]
        i += 1
    return res


@njit(cache=True)
def _fmax(a, b):
    """``np.fmax(a, b)``: the other value where one is NaN, as the repair's accumulate does."""
    return b if (b > a or a != a) else a


@njit(cache=True, error_model="numpy")
def _rescale_gaps(gaps, scale, min_gap, out):
    P, n = scale.shape
    q = n - 1
    hi = 1.0 - n * min_gap
    g = np.empty(n)
    for p in range(P):
        for i in range(n):
            g[i] = gaps[i] * scale[p, i]
        total = _pairwise_sum(g)
        acc = 0.0
        run = -np.inf
        for i in range(q):
            acc += g[i] / total  # positive spans: increasing, so repair needs no sort
            off = min_gap * (i + 1.0)
            run = _fmax(run, acc - off)
            out[p, i] = min(max(run, 0.0), hi) + off


def uniform_knots(n_control: int, degree: int = 3) -> np.ndarray:
    """Interior knots equally spaced on [0, 1], shape ``(n_control - degree - 1,)``."""
    q = n_control - degree - 1
    return np.linspace(0.0, 1.0, q + 2)[1:-1]


def chord_knots(params: np.ndarray, n_control: int, degree: int = 3) -> np.ndarray:
    """Interior knots by parameter averaging for least squares (Piegl & Tiller, eq. 9.69).

    With ``W`` data parameters ``params`` and ``n`` control points, ``d = W / (n - k)`` and
    ``u_j = (1 - a) params[i-1] + a params[i]`` with ``i = floor(j d)``, ``a = j d - i``, so each
    knot span holds about the same number of data points and knots follow the chord lengths.
    With ``W <= n - k`` (no more points than knot spans) the knots are the parameters
    interpolated at ``j (W - 1) / (n - k)``.

    Returns
    -------
    ndarray, shape (n_control - degree - 1,)
    """
    params = np.asarray(params, dtype=float)
    W = len(params)
    q = n_control - degree - 1
    j = np.arange(1, q + 1)
    if W > q + 1:
        # Fractional index into the parameters: eq. 9.69.
        index = j * W / (n_control - degree) - 1.0
    else:
        # Too few points for eq. 9.69: its first indices would fall to 0 or below and pile
        # knots onto params[0]. Spread them evenly over the points instead (2 points: uniform).
        index = j * (W - 1) / (q + 1)
    knots = np.interp(index, np.arange(W), params)
    return repair_knots(knots, min_knot_gap(q, 0.01))


def _writable(a) -> bool:
    return isinstance(a, np.ndarray) and a.flags.writeable


def fit_control_points(
    knots: np.ndarray,
    params: np.ndarray,
    points: np.ndarray,
    degree: int = 3,
    *,
    pin_ends: bool = True,
    regularization: float = DEFAULT_REGULARIZATION,
) -> np.ndarray:
    """Least-squares control points, ends pinned exactly to the first and last point.

    Minimises ``sum_i |C(params_i) - points_i|^2 + lam * |D2 c|^2`` over the control points,
    where ``D2`` is the second difference of the control polygon and
    ``lam = regularization * mean(diag(B^T B))``. With ``pin_ends`` the first and last control
    points are fixed to ``points[0]`` and ``points[-1]`` (a clamped spline passes through them)
    and only the interior ones are solved for: a constrained solve, not a heavy weight.

    Parameters
    ----------
    knots : ndarray, shape (m,) or (P, m)
    params : ndarray, shape (W,)
    points : ndarray, shape (W, 3)
    degree : int
    pin_ends : bool
    regularization : float
        0 gives the plain least-squares fit (``make_lsq_spline`` when ``pin_ends=False``).

    Returns
    -------
    ndarray, shape (n, 3) or (P, n, 3)
    """
    knots = np.asarray(knots, dtype=float)
    single = knots.ndim == 1
    t = np.ascontiguousarray(knots[None] if single else knots)
    # Writable, always: numba compiles read-only arrays (a Problem's) as another signature,
    # which a warm-up of one kind would leave to compile inside a timed solve.
    u = np.array(params, dtype=float, order="C", copy=None if _writable(params) else True)
    y = np.array(points, dtype=float, order="C", copy=None if _writable(points) else True)
    if y.shape != (len(u), 3):
        raise ValueError(f"points must be (W, 3) with W = len(params), got {y.shape}")
    if not regularization >= 0.0:
        raise ValueError(f"regularization must be >= 0, got {regularization}")
    P, n = len(t), t.shape[1] - degree - 1
    N = n - 2 if pin_ends else n
    c = np.empty((P, n, 3))
    A, rhs = np.empty((P, N, N)), np.empty((P, N, 3))
    ok = _fit(t, u, y, degree, float(regularization), pin_ends, c, A, rhs)
    if not ok.all():
        # Rounding defeated the Cholesky factorisation (a nearly singular system): LU instead.
        lo = 1 if pin_ends else 0
        c[~ok, lo : lo + N] = np.linalg.solve(A[~ok], rhs[~ok])
        if pin_ends:  # the kernel pins the ends only of the fits it solved
            c[~ok, 0], c[~ok, -1] = y[0], y[-1]
    return c[0] if single else c


# Compiled: the normal equations are banded (a basis function overlaps 2 degree + 1 others),
# so assembly and a banded Cholesky solve cost less than numpy's calls to build them densely.


@njit(cache=True, error_model="numpy")
def _fit(t, u, y, k, reg, pin, c, A, rhs):
    """Pinned (or free) regularised least-squares control points into ``c``.

    ``A`` and ``rhs`` receive each spline's system (interior unknowns when ``pin``); the
    returned flags are False where the Cholesky factorisation failed and ``c`` is left unset.
    """
    P, m = t.shape
    n = m - k - 1
    W = u.shape[0]
    N = A.shape[1]
    lo = 1 if pin else 0
    left, right = np.empty(k + 1), np.empty(k + 1)
    ndu, a, ders = np.empty((k + 1, k + 1)), np.empty((2, k + 1)), np.empty((1, k + 1))
    G = np.zeros((n, n))  # normal matrix B^T B + lam D2^T D2, all columns
    g = np.zeros((n, 3))  # B^T y
    L = np.zeros((N, N))
    band = max(k, 2)  # half-bandwidth of G
    ok = np.ones(P, dtype=np.bool_)
    for p in range(P):
        tp = t[p]
        G[:] = 0.0
        g[:] = 0.0
        s = k
        for w in range(W):
            x = u[w]
            if x < tp[s]:
                s = k
            while s < n - 1 and tp[s + 1] <= x:
                s += 1
            _derivative_basis(tp, s, x, k, 0, left, right, ndu, a, ders)
            for r1 in range(k + 1):
                i, b1 = s - k + r1, ders[0, r1]
                for e in range(3):
                    g[i, e] += b1 * y[w, e]
                for r2 in range(k + 1):
                    G[i, s - k + r2] += b1 * ders[0, r2]
        trace = 0.0
        for i in range(n):
            trace += G[i, i]
        lam = reg * trace / n
        for r in range(n - 2):  # one row (1, -2, 1) of D2 at columns r .. r + 2
            for i in range(3):
                for j in range(3):
                    G[r + i, r + j] += lam * (1.0 if i != 1 else -2.0) * (1.0 if j != 1 else -2.0)
        for i in range(N):
            for j in range(N):
                A[p, i, j] = G[lo + i, lo + j]
            for e in range(3):
                rhs[p, i, e] = g[lo + i, e]
                if pin:  # the known end points move to the right-hand side
                    rhs[p, i, e] -= G[lo + i, 0] * y[0, e] + G[lo + i, n - 1] * y[W - 1, e]
        # Banded Cholesky A = L L^T, then two triangular solves.
        for j in range(N):
            j0 = max(0, j - band)
            d = A[p, j, j]
            for q in range(j0, j):
                d -= L[j, q] * L[j, q]
            if not d > 0.0:
                ok[p] = False
                break
            L[j, j] = math.sqrt(d)
            for i in range(j + 1, min(N, j + band + 1)):
                v = A[p, i, j]
                for q in range(max(0, i - band), j):
                    v -= L[i, q] * L[j, q]
                L[i, j] = v / L[j, j]
        if not ok[p]:
            continue
        for e in range(3):
            for i in range(N):  # L z = rhs
                v = rhs[p, i, e]
                for q in range(max(0, i - band), i):
                    v -= L[i, q] * c[p, lo + q, e]
                c[p, lo + i, e] = v / L[i, i]
            for i in range(N - 1, -1, -1):  # L^T x = z
                v = c[p, lo + i, e]
                for q in range(i + 1, min(N, i + band + 1)):
                    v -= L[q, i] * c[p, lo + q, e]
                c[p, lo + i, e] = v / L[i, i]
        if pin:
            for e in range(3):
                c[p, 0, e], c[p, n - 1, e] = y[0, e], y[W - 1, e]
    return ok

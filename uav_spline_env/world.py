"""Obstacle world: vertical cylinders, axis-aligned boxes, the airspace, exact signed distances.

All lengths are metres. A *signed distance* is positive outside an obstacle, zero on its surface
and negative inside (minus the depth to the nearest surface). Both shapes are convex, so the
formulas below are exact, not bounds:

* Cylinder with centre ``(cx, cy)``, radius ``r`` and z-range ``[z0, z1]``: with the radial
  excess ``dr = hypot(x - cx, y - cy) - r`` and the axial excess ``dz = |z - zc| - hz``
  (``zc``, ``hz`` the mid-height and half-height),
  ``d = hypot(max(dr, 0), max(dz, 0)) + min(max(dr, dz), 0)``.
* Box with centre ``c`` and half-extent ``h``: with ``q = |p - c| - h``,
  ``d = |max(q, 0)| + min(max_i q_i, 0)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Box", "Cylinder", "ObstacleField", "Scenario"]


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder (tower, pole, silo).

    Parameters
    ----------
    center : tuple of float
        ``(x, y)`` of the axis, m.
    radius : float
        Radius, m, > 0.
    z : tuple of float
        ``(z_min, z_max)`` of the cylinder, m, ``z_min < z_max``.
    """

    center: tuple[float, float]
    radius: float
    z: tuple[float, float]


@dataclass(frozen=True)
class Box:
    """An axis-aligned box (building, container).

    Parameters
    ----------
    min, max : tuple of float
        Opposite corners ``(x, y, z)``, m, with ``min < max`` on every axis.
    """

    min: tuple[float, float, float]
    max: tuple[float, float, float]


Obstacle = Cylinder | Box


@dataclass(frozen=True)
class Scenario:
    """One planning problem: airspace, start, goal, safety buffer, obstacles.

    Parameters
    ----------
    name : str
        Identifier used in results and file names.
    bounds : tuple
        ``((x0, x1), (y0, y1), (z0, z1))`` of the airspace, m.
    start, goal : tuple of float
        ``(x, y, z)``, m.
    buffer : float
        Required clearance from every obstacle surface, m (paper: 5).
    obstacles : tuple of Cylinder or Box
        The obstacles, in file order (indices in error messages refer to it).
    waypoints : tuple of tuple of float, optional
        A raw track ``(x, y, z)`` to smooth; when ``None`` the planner makes one.
    """

    name: str
    bounds: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    buffer: float = 5.0
    obstacles: tuple[Obstacle, ...] = ()
    waypoints: tuple[tuple[float, float, float], ...] | None = None
    _field: ObstacleField = field(init=False, repr=False, compare=False)
    _bounds: np.ndarray = field(init=False, repr=False, compare=False)
    _bands: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_field", ObstacleField(self.obstacles))
        object.__setattr__(self, "_bounds", np.asarray(self.bounds, dtype=float))
        object.__setattr__(self, "_bands", {})

    @property
    def field(self) -> ObstacleField:
        """The vectorised obstacle set (built once)."""
        return self._field

    @property
    def bounds_array(self) -> np.ndarray:
        """Bounds as a ``(3, 2)`` float array, m."""
        return np.asarray(self.bounds, dtype=float)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Least signed distance from each point to any obstacle surface, m; shape ``(...,)``."""
        return self._field.signed_distance(points)

    def clearance_band(self, reach: float) -> ClearanceBand:
        """The :class:`ClearanceBand` of this scenario for ``reach`` (built once, then cached)."""
        key = float(reach)
        if key not in self._bands:
            self._bands[key] = ClearanceBand(self._field, self._bounds, key)
        return self._bands[key]

    def bounds_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point to the airspace boundary, m, negative outside; ``(...,)``."""
        p = np.asarray(points, dtype=float)
        d = np.minimum(p - self._bounds[:, 0], self._bounds[:, 1] - p)
        # Three elementwise minima: a reduction over a trailing axis of 3 is slow in numpy.
        return np.minimum(np.minimum(d[..., 0], d[..., 1]), d[..., 2])

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.pop("_field", None)
        state.pop("_bounds", None)
        state.pop("_bands", None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.__post_init__()


class ObstacleField:
    """All obstacles of a scenario as flat arrays, for vectorised exact distances.

    Parameters
    ----------
    obstacles : sequence of Cylinder or Box
    """

    def __init__(self, obstacles: tuple[Obstacle, ...] | list[Obstacle]) -> None:
        cyl = [o for o in obstacles if isinstance(o, Cylinder)]
        box = [o for o in obstacles if isinstance(o, Box)]
        self.n_cylinders = len(cyl)
        self.n_boxes = len(box)
        # Index of each column in the original obstacle order, for per-obstacle reporting.
        self.order = np.array(
            [i for i, o in enumerate(obstacles) if isinstance(o, Cylinder)]
            + [i for i, o in enumerate(obstacles) if isinstance(o, Box)],
            dtype=int,
        )
        self.cyl_xy = np.array([c.center for c in cyl], dtype=float).reshape(-1, 2)
        self.cyl_r = np.array([c.radius for c in cyl], dtype=float)
        z = np.array([c.z for c in cyl], dtype=float).reshape(-1, 2)
        self.cyl_zc = z.mean(axis=1)
        self.cyl_hz = 0.5 * (z[:, 1] - z[:, 0])
        lo = np.array([b.min for b in box], dtype=float).reshape(-1, 3)
        hi = np.array([b.max for b in box], dtype=float).reshape(-1, 3)
        self.box_c = 0.5 * (lo + hi)
        self.box_h = 0.5 * (hi - lo)

    def __len__(self) -> int:
        return self.n_cylinders + self.n_boxes

    def distances(self, points: np.ndarray) -> np.ndarray:
        """Signed distance from every point to every obstacle.

        Parameters
        ----------
        points : ndarray, shape (..., 3)

        Returns
        -------
        ndarray, shape (..., n_obstacles)
            Columns are cylinders first, then boxes (``self.order`` maps them back).
        """
        p = np.asarray(points, dtype=float)
        # One (..., n) array per coordinate: reductions over a trailing axis of 3 are slow.
        x, y, z = (p[..., i, None] for i in range(3))
        out = []
        if self.n_cylinders:
            dx, dy = x - self.cyl_xy[:, 0], y - self.cyl_xy[:, 1]
            dr = np.sqrt(dx * dx + dy * dy) - self.cyl_r
            dz = np.abs(z - self.cyl_zc) - self.cyl_hz
            a, b = np.maximum(dr, 0.0), np.maximum(dz, 0.0)
            outside = np.sqrt(a * a + b * b)
            out.append(outside + np.minimum(np.maximum(dr, dz), 0.0))
        if self.n_boxes:
            c, h = self.box_c, self.box_h
            qx = np.abs(x - c[:, 0]) - h[:, 0]
            qy = np.abs(y - c[:, 1]) - h[:, 1]
            qz = np.abs(z - c[:, 2]) - h[:, 2]
            ex, ey, ez = np.maximum(qx, 0.0), np.maximum(qy, 0.0), np.maximum(qz, 0.0)
            outside = np.sqrt(ex * ex + ey * ey + ez * ez)
            out.append(outside + np.minimum(np.maximum(np.maximum(qx, qy), qz), 0.0))
        if not out:
            return np.full(p.shape[:-1] + (0,), np.inf)
        return out[0] if len(out) == 1 else np.concatenate(out, axis=-1)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Least signed distance to any obstacle, m; shape ``points.shape[:-1]``.

        ``+inf`` when there are no obstacles.
        """
        d = self.distances(points)
        if d.shape[-1] == 0:
            return np.full(d.shape[:-1], np.inf)
        return d.min(axis=-1)

    def signed_distance_and_gradient(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Least signed distance and its gradient with respect to the point.

        Parameters
        ----------
        points : ndarray, shape (..., 3)

        Returns
        -------
        d : ndarray, shape (...)
            As :meth:`signed_distance`.
        grad : ndarray, shape (..., 3)
            Unit-length almost everywhere (the gradient of the nearest obstacle's distance);
            zero where there are no obstacles.
        """
        p = np.asarray(points, dtype=float)
        d_all = self.distances(p)
        if d_all.shape[-1] == 0:
            return np.full(p.shape[:-1], np.inf), np.zeros_like(p)
        j = d_all.argmin(axis=-1)
        d = np.take_along_axis(d_all, j[..., None], axis=-1)[..., 0]
        grad = np.zeros_like(p)
        is_cyl = j < self.n_cylinders
        if self.n_cylinders and is_cyl.any():
            jc = j[is_cyl]
            pc = p[is_cyl]
            dxy = pc[:, :2] - self.cyl_xy[jc]
            rho = np.sqrt((dxy**2).sum(axis=-1))
            e_r = dxy / np.maximum(rho, 1e-12)[:, None]
            dr = rho - self.cyl_r[jc]
            sz = np.sign(pc[:, 2] - self.cyl_zc[jc])
            sz[sz == 0] = 1.0
            dz = np.abs(pc[:, 2] - self.cyl_zc[jc]) - self.cyl_hz[jc]
            g = np.zeros_like(pc)
            out = (dr > 0) | (dz > 0)
            a, b = np.maximum(dr, 0.0), np.maximum(dz, 0.0)
            n = np.maximum(np.hypot(a, b), 1e-12)
            g[:, :2] = np.where(out[:, None], (a / n)[:, None] * e_r, 0.0)
            g[:, 2] = np.where(out, b / n * sz, 0.0)
            inside_r = ~out & (dr >= dz)
            inside_z = ~out & (dr < dz)
            g[inside_r, :2] = e_r[inside_r]
            g[inside_z, 2] = sz[inside_z]
            grad[is_cyl] = g
        is_box = ~is_cyl
        if self.n_boxes and is_box.any():
            jb = j[is_box] - self.n_cylinders
            pb = p[is_box]
            rel = pb - self.box_c[jb]
            s = np.sign(rel)
            s[s == 0] = 1.0
            q = np.abs(rel) - self.box_h[jb]
            qp = np.maximum(q, 0.0)
            n = np.sqrt((qp**2).sum(axis=-1))
            out = n > 0
            g = np.where(out[:, None], qp * s / np.maximum(n, 1e-12)[:, None], 0.0)
            k = q.argmax(axis=-1)
            rows = np.nonzero(~out)[0]
            g[rows, k[rows]] = s[rows, k[rows]]
            grad[is_box] = g
        return d, grad


class ClearanceBand:
    """Exact clearance near the obstacles, cheap far from them (for the cost's penalty band).

    The horizontal plane is cut into square cells; each cell lists the obstacles whose
    footprint comes within ``reach`` of it. A point is measured only against its cell's list,
    so the result is the exact least signed distance whenever that distance is below
    ``reach``, and some value >= ``reach`` otherwise (or ``+inf`` with no candidate). That is
    all a penalty that vanishes beyond ``reach`` needs, at a fraction of the work of
    :meth:`ObstacleField.signed_distance` in cluttered scenes.

    Parameters
    ----------
    field : ObstacleField
    bounds : ndarray, shape (3, 2)
        Airspace, m; the grid covers it plus ``reach`` on every side (points beyond use the
        nearest edge cell).
    reach : float
        Band width, m (buffer plus margin).
    cell : float
        Cell size, m.
    """

    def __init__(
        self, field: ObstacleField, bounds: np.ndarray, reach: float, cell: float = 25.0
    ) -> None:
        self.reach = float(reach)
        self.cell = float(cell)
        b = np.asarray(bounds, dtype=float)
        self.origin = b[:2, 0] - reach
        extent = b[:2, 1] + reach - self.origin
        self.shape = tuple(int(v) for v in np.maximum(np.ceil(extent / cell), 1))
        nx, ny = self.shape
        lo = self.origin + cell * np.stack(
            np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij"), -1
        )
        lo = lo.reshape(-1, 2)
        hi = lo + cell
        # Every obstacle as a vertical extrusion of a rounded rectangle: centre (cx, cy),
        # half-sides (hx, hy), corner radius r, mid-height cz and half-height hz. A cylinder
        # is (hx, hy) = 0 with r its radius, a box has r = 0; one exact formula covers both.
        cols = [
            np.r_[field.cyl_xy[:, 0], field.box_c[:, 0]],
            np.r_[field.cyl_xy[:, 1], field.box_c[:, 1]],
            np.r_[np.zeros(field.n_cylinders), field.box_h[:, 0]],
            np.r_[np.zeros(field.n_cylinders), field.box_h[:, 1]],
            np.r_[field.cyl_r, np.zeros(field.n_boxes)],
            np.r_[field.cyl_zc, field.box_c[:, 2]],
            np.r_[field.cyl_hz, field.box_h[:, 2]],
        ]
        self.params = np.stack(cols) if len(field) else np.zeros((7, 0))
        cx, cy, hx, hy, r = self.params[:5]
        # Horizontal distance from each cell rectangle to each footprint's rectangle core,
        # minus the corner radius: <= reach means the obstacle can be within reach.
        o_lo, o_hi = np.c_[cx - hx, cy - hy], np.c_[cx + hx, cy + hy]
        gap = _rect_gap(lo[:, None, :], hi[:, None, :], o_lo, o_hi) - r
        # Candidate lists per cell in compressed form: cell i owns entries start[i]:start[i+1].
        self.start, self.index = _compressed(gap <= reach)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Banded least signed distance, shape ``points.shape[:-1]`` (see class notes)."""
        (x, y, z), shape, (pt, j, has, seg) = _band_pairs(self, points)
        best = np.full(x.shape, np.inf)
        # Only the (point, candidate) pairs that exist are computed: most cells are empty.
        if len(pt):
            cx, cy, hx, hy, r, cz, hz = np.take(self.params, j, axis=1)
            d = _extruded_distance(x[pt], y[pt], z[pt], cx, cy, hx, hy, r, cz, hz)
            best[has] = np.minimum.reduceat(d, seg)
        return best.reshape(shape)

    def distance_and_gradient(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`distance` and its gradient with respect to the points.

        Returns
        -------
        d : ndarray, shape ``points.shape[:-1]``
        grad : ndarray, shape ``points.shape``
            The nearest candidate's distance gradient (unit length almost everywhere); zero
            where there is no candidate. Exact wherever ``d < reach``, like ``d``.
        """
        (x, y, z), shape, (pt, j, has, seg) = _band_pairs(self, points)
        best = np.full(x.shape, np.inf)
        grad = np.zeros((len(x), 3))
        if len(pt):
            cx, cy, hx, hy, r, cz, hz = np.take(self.params, j, axis=1)
            d, gx, gy, gz = _extruded_distance_and_gradient(
                x[pt], y[pt], z[pt], cx, cy, hx, hy, r, cz, hz
            )
            dmin = np.minimum.reduceat(d, seg)
            best[has] = dmin
            # The first pair of each point that attains its minimum.
            counts = np.diff(np.r_[seg, len(d)])
            hit = np.flatnonzero(d == np.repeat(dmin, counts))
            first = hit[np.unique(pt[hit], return_index=True)[1]]
            grad[pt[first]] = np.stack([gx[first], gy[first], gz[first]], axis=1)
        return best.reshape(shape), grad.reshape(shape + (3,))


def _extruded_distance_and_gradient(x, y, z, cx, cy, hx, hy, r, cz, hz):
    """:func:`_extruded_distance` and its gradient ``(gx, gy, gz)`` (one subgradient at kinks)."""
    dx, dy, dz = x - cx, y - cy, z - cz
    sx, sy, sz = (np.where(v >= 0.0, 1.0, -1.0) for v in (dx, dy, dz))
    qx, qy = np.abs(dx) - hx, np.abs(dy) - hy
    ex, ey = np.maximum(qx, 0.0), np.maximum(qy, 0.0)
    n2 = np.hypot(ex, ey)
    out2 = n2 > 0.0
    inv2 = 1.0 / np.where(out2, n2, 1.0)
    along_x = qx >= qy
    # Gradient of the 2D (rounded rectangle) distance: outward from the core, or toward the
    # nearest side when inside it.
    g2x = np.where(out2, ex * sx * inv2, np.where(along_x, sx, 0.0))
    g2y = np.where(out2, ey * sy * inv2, np.where(along_x, 0.0, sy))
    d2 = n2 + np.minimum(np.maximum(qx, qy), 0.0) - r
    qz = np.abs(dz) - hz
    e2, ez = np.maximum(d2, 0.0), np.maximum(qz, 0.0)
    n = np.hypot(e2, ez)
    out = n > 0.0
    inv = 1.0 / np.where(out, n, 1.0)
    side = d2 >= qz
    gx = np.where(out, e2 * inv, np.where(side, 1.0, 0.0)) * g2x
    gy = np.where(out, e2 * inv, np.where(side, 1.0, 0.0)) * g2y
    gz = np.where(out, ez * inv, np.where(side, 0.0, 1.0)) * sz
    d = n + np.minimum(np.maximum(d2, qz), 0.0)
    return d, gx, gy, gz


def _extruded_distance(x, y, z, cx, cy, hx, hy, r, cz, hz) -> np.ndarray:
    """Exact signed distance to vertical extrusions of rounded rectangles (broadcasting)."""
    qx = np.abs(x - cx) - hx
    qy = np.abs(y - cy) - hy
    d2 = (
        np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0)) + np.minimum(np.maximum(qx, qy), 0.0) - r
    )
    qz = np.abs(z - cz) - hz
    return np.hypot(np.maximum(d2, 0.0), np.maximum(qz, 0.0)) + np.minimum(np.maximum(d2, qz), 0.0)


def _band_pairs(band: ClearanceBand, points: np.ndarray):
    """Flattened coordinates, output shape and (point, candidate) pairs of ``points``."""
    p = np.asarray(points, dtype=float)
    x, y, z = (np.ascontiguousarray(p[..., i]).ravel() for i in range(3))
    nx, ny = band.shape
    fx = np.minimum(np.maximum((x - band.origin[0]) * (1.0 / band.cell), 0.0), nx - 1)
    fy = np.minimum(np.maximum((y - band.origin[1]) * (1.0 / band.cell), 0.0), ny - 1)
    cell = fx.astype(np.intp) * ny + fy.astype(np.intp)
    return (x, y, z), p.shape[:-1], _pairs(cell, band.start, band.index)


def _compressed(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row-compressed True columns of ``mask``: ``(start (rows + 1,), index (nnz,))``."""
    rows, cols = np.nonzero(mask)
    start = np.zeros(mask.shape[0] + 1, dtype=np.intp)
    np.cumsum(np.bincount(rows, minlength=mask.shape[0]), out=start[1:])
    return start, cols.astype(np.intp)


def _pairs(
    cell: np.ndarray, start: np.ndarray, index: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every (point, candidate) pair for points in ``cell``, grouped by point.

    Returns the point of each pair, its obstacle index, the points that have candidates
    and where each such point's run of pairs starts (for ``np.minimum.reduceat``).
    """
    lo = start[cell]
    cnt = start[cell + 1] - lo
    run_start = np.cumsum(cnt) - cnt
    total = int(run_start[-1] + cnt[-1]) if len(cnt) else 0
    has = cnt > 0
    pt = np.repeat(np.arange(len(cell)), cnt)
    # Pair i of point p sits at index[lo[p] + (i - run_start[p])].
    j = index[np.arange(total) + np.repeat(lo - run_start, cnt)]
    return pt, j, has, run_start[has]


def _rect_gap(lo: np.ndarray, hi: np.ndarray, olo: np.ndarray, ohi: np.ndarray) -> np.ndarray:
    """Distance between axis-aligned rectangles ``[lo, hi]`` and ``[olo, ohi]`` (0 if they meet)."""
    gap = np.maximum(np.maximum(olo - hi, lo - ohi), 0.0)
    return np.sqrt((gap * gap).sum(axis=-1))

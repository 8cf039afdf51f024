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

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

__all__ = [
    "Box",
    "ClearanceBand",
    "Cylinder",
    "Obstacle",
    "ObstacleField",
    "Scenario",
]

#: Most cells a side of a :class:`ClearanceBand` grid (bounds the memory of far-flung obstacles).
MAX_BAND_CELLS = 256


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
        """Least signed distance from each point to any obstacle surface, m; shape ``(...,)``.

        ``+inf`` without obstacles. Compiled: the clearance band of unlimited reach, whose one
        cell lists every obstacle (:class:`ObstacleField` is the numpy brute force).
        """
        return self.clearance_band(np.inf).distance(points)

    def clearance_band(self, reach: float) -> ClearanceBand:
        """The :class:`ClearanceBand` of this scenario for ``reach`` (built once, then cached)."""
        key = float(reach)
        if key not in self._bands:
            self._bands[key] = ClearanceBand(self._field, self._bounds, key)
        return self._bands[key]

    def bounds_distance(self, points: np.ndarray) -> np.ndarray:
        """Gap from each point to the nearest airspace wall, m; ``(...,)``.

        ``min`` over the axes of the distance to that axis's two walls: the exact distance
        to the boundary inside, minus the largest per-axis excess outside (not the Euclidean
        distance to the box there).
        """
        flat, shape = _flat_points(points)
        out = np.empty(len(flat))
        _bounds_distance(flat, self._bounds, out, _NO_WALL)
        return out.reshape(shape)

    def nearest_wall(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`bounds_distance` and which wall it is to, ``(...,)`` each.

        Walls 0, 1, 2 are the lower x, y, z bounds (the gap grows with that coordinate),
        3, 4, 5 the upper ones (it shrinks): what the cost's gradient needs.
        """
        flat, shape = _flat_points(points)
        out = np.empty(len(flat))
        wall = np.empty(len(flat), dtype=np.intp)
        _bounds_distance(flat, self._bounds, out, wall)
        return out.reshape(shape), wall.reshape(shape)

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
            # No floor on the norm: 1e-14 m outside, one made the gradient 0.014 long.
            n = np.where(out, np.hypot(a, b), 1.0)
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
            g = np.where(out[:, None], qp * s / np.where(out, n, 1.0)[:, None], 0.0)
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
        Airspace, m. The grid covers it and every obstacle's footprint, plus ``reach`` on
        every side, so a point beyond the grid (which uses the nearest edge cell) is farther
        than ``reach`` from every obstacle.
    reach : float
        Band width, m (buffer plus margin); ``inf`` gives one cell listing every obstacle, so
        the distance is exact everywhere (:meth:`Scenario.signed_distance`).
    cell : float
        Cell size, m (unused with an unlimited reach); grown where the covered area would
        need more than :data:`MAX_BAND_CELLS` cells a side.
    """

    def __init__(
        self, field: ObstacleField, bounds: np.ndarray, reach: float, cell: float = 25.0
    ) -> None:
        self.reach = float(reach)
        unlimited = self.reach == np.inf  # one cell listing every obstacle: exact everywhere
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
        b = np.asarray(bounds, dtype=float)
        cx, cy, hx, hy, r = self.params[:5]
        # Obstacles may lie partly or wholly outside the airspace, and a curve may leave it.
        lo_xy = np.minimum(b[:2, 0], np.r_[(cx - hx - r).min(initial=np.inf),
                                           (cy - hy - r).min(initial=np.inf)])
        hi_xy = np.maximum(b[:2, 1], np.r_[(cx + hx + r).max(initial=-np.inf),
                                           (cy + hy + r).max(initial=-np.inf)])
        self.origin = lo_xy if unlimited else lo_xy - reach
        extent = hi_xy + (0.0 if unlimited else reach) - self.origin
        self.cell = np.inf if unlimited else max(float(cell), extent.max() / MAX_BAND_CELLS)
        self.shape = (1, 1) if unlimited else tuple(
            int(v) for v in np.maximum(np.ceil(extent / self.cell), 1)
        )
        nx, ny = self.shape
        if unlimited:
            self.start = np.array([0, len(field)], dtype=np.intp)
            self.index = np.arange(len(field), dtype=np.intp)
        else:
            self.start, self.index = _candidates(self.origin, self.cell, self.shape,
                                                 self.params[:5], self.reach)
        self._kernel_args = (
            *self.origin,
            1.0 / self.cell,
            nx,
            ny,
            self.start,
            self.index,
            self.params,
        )

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Banded least signed distance, shape ``points.shape[:-1]`` (see class notes)."""
        flat, shape = _flat_points(points)
        out = np.empty(len(flat))
        _band_query(flat, *self._kernel_args, out, np.empty((0, 3)))
        return out.reshape(shape)

    def distance_and_gradient(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`distance` and its gradient with respect to the points.

        Returns
        -------
        d : ndarray, shape ``points.shape[:-1]``
        grad : ndarray, shape ``points.shape``
            The nearest candidate's distance gradient (unit length almost everywhere); zero
            where there is no candidate. Exact wherever ``d < reach``, like ``d``.
        """
        flat, shape = _flat_points(points)
        out = np.empty(len(flat))
        grad = np.zeros((len(flat), 3))
        _band_query(flat, *self._kernel_args, out, grad)
        return out.reshape(shape), grad.reshape(shape + (3,))


def _flat_points(points: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
    p = np.asarray(points, dtype=float)
    return np.ascontiguousarray(p.reshape(-1, 3)), p.shape[:-1]


#: ``wall`` argument of :func:`_bounds_distance` when only the gaps are wanted (the cost).
_NO_WALL = np.empty(0, dtype=np.intp)


@njit(cache=True)
def _bounds_distance(points, bounds, out, wall):
    # Walls 0-2: the lower x, y, z bounds; 3-5 the upper ones. An empty `wall` is not filled.
    with_wall = wall.shape[0] > 0
    for i in range(points.shape[0]):
        x0, x1, x2 = points[i, 0], points[i, 1], points[i, 2]
        if with_wall:
            jmin, d = 0, x0 - bounds[0, 0]
            for j in range(1, 6):
                g = points[i, j] - bounds[j, 0] if j < 3 else bounds[j - 3, 1] - points[i, j - 3]
                if g < d:
                    jmin, d = j, g
            out[i], wall[i] = d, jmin
        else:
            out[i] = min(x0 - bounds[0, 0], x1 - bounds[1, 0], x2 - bounds[2, 0],
                         bounds[0, 1] - x0, bounds[1, 1] - x1, bounds[2, 1] - x2)


# The band's per-point work is a short loop over a cell's few candidates: compiled, because in
# numpy the bookkeeping of variable-length candidate lists costs ten times the arithmetic.


@njit(cache=True)
def _cell_of(x, y, ox, oy, inv_cell, nx, ny):
    fx = min(max((x - ox) * inv_cell, 0.0), nx - 1.0)
    fy = min(max((y - oy) * inv_cell, 0.0), ny - 1.0)
    return int(fx) * ny + int(fy)


@njit(cache=True)
def _norm2(a, b):
    # Not math.hypot: its overflow guard costs more than the rest of a distance, and
    # coordinates in metres are nowhere near overflow.
    return math.sqrt(a * a + b * b)


@njit(cache=True)
def _extruded_distance(x, y, z, prm, j):
    """Exact signed distance from a point to extruded rounded rectangle ``j`` of ``prm``."""
    qx = abs(x - prm[0, j]) - prm[2, j]
    qy = abs(y - prm[1, j]) - prm[3, j]
    d2 = _norm2(max(qx, 0.0), max(qy, 0.0)) + min(max(qx, qy), 0.0) - prm[4, j]
    qz = abs(z - prm[5, j]) - prm[6, j]
    return _norm2(max(d2, 0.0), max(qz, 0.0)) + min(max(d2, qz), 0.0)


@njit(cache=True)
def _band_query(points, ox, oy, inv_cell, nx, ny, start, index, prm, out, grad):
    """Banded distance of each point into ``out``; with ``grad`` of shape ``(N, 3)`` (not
    ``(0, 3)``) also the nearest candidate's gradient."""
    with_grad = grad.shape[0] > 0
    for i in range(points.shape[0]):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        if not (x == x and y == y and z == z):  # NaN: no cell to look in
            out[i] = np.nan
            continue
        cell = _cell_of(x, y, ox, oy, inv_cell, nx, ny)
        best = np.inf
        for e in range(start[cell], start[cell + 1]):
            j = index[e]
            d = _extruded_distance(x, y, z, prm, j)
            if d < best:  # strict: the first candidate attaining the minimum gives the gradient
                best = d
                if with_grad:
                    _extruded_gradient(x, y, z, prm, j, grad[i])
        out[i] = best


@njit(cache=True)
def _extruded_gradient(x, y, z, prm, j, g):
    """Gradient of :func:`_extruded_distance` into ``g`` (one subgradient at kinks)."""
    dx, dy, dz = x - prm[0, j], y - prm[1, j], z - prm[5, j]
    sx = 1.0 if dx >= 0.0 else -1.0
    sy = 1.0 if dy >= 0.0 else -1.0
    sz = 1.0 if dz >= 0.0 else -1.0
    qx, qy = abs(dx) - prm[2, j], abs(dy) - prm[3, j]
    ex, ey = max(qx, 0.0), max(qy, 0.0)
    n2 = _norm2(ex, ey)
    # 2D (rounded rectangle) part: outward from the core, or toward the nearest side inside it.
    if n2 > 0.0:
        g2x, g2y = ex * sx / n2, ey * sy / n2
    elif qx >= qy:
        g2x, g2y = sx, 0.0
    else:
        g2x, g2y = 0.0, sy
    d2 = n2 + min(max(qx, qy), 0.0) - prm[4, j]
    qz = abs(dz) - prm[6, j]
    e2, ez = max(d2, 0.0), max(qz, 0.0)
    n = _norm2(e2, ez)
    if n > 0.0:
        w2, wz = e2 / n, ez / n
    elif d2 >= qz:
        w2, wz = 1.0, 0.0
    else:
        w2, wz = 0.0, 1.0
    g[0], g[1], g[2] = w2 * g2x, w2 * g2y, wz * sz


def _candidates(
    origin: np.ndarray, cell: float, shape: tuple[int, int], footprints: np.ndarray, reach: float
) -> tuple[np.ndarray, np.ndarray]:
    """Obstacles that can come within ``reach`` of each grid cell, row-compressed.

    Parameters
    ----------
    origin : ndarray, shape (2,)
        Lower corner of cell 0, m.
    cell : float
        Cell size, m.
    shape : (nx, ny)
        Cell ``(i, j)`` is number ``i * ny + j``.
    footprints : ndarray, shape (5, K)
        ``cx, cy, hx, hy, r`` of each obstacle (rounded rectangles).
    reach : float

    Returns
    -------
    start : ndarray, shape (nx * ny + 1,)
    index : ndarray
        Cell ``c`` lists obstacles ``index[start[c]:start[c + 1]]``, ascending.
    """
    nx, ny = shape
    cx, cy, hx, hy, r = footprints
    core_lo, core_hi = np.stack([cx - hx, cy - hy], -1), np.stack([cx + hx, cy + hy], -1)
    # Only the block of cells around each footprint's box can be within reach (one cell of
    # slack against rounding); every cell of every block is then tested exactly, in one go.
    first = np.floor((core_lo - (r + reach)[:, None] - origin) / cell).astype(np.intp) - 1
    last = np.floor((core_hi + (r + reach)[:, None] - origin) / cell).astype(np.intp) + 1
    first = np.maximum(first, 0)
    last = np.minimum(last, np.array([nx - 1, ny - 1]))
    size = np.maximum(last - first + 1, 0)
    count = size[:, 0] * size[:, 1]
    owner = np.repeat(np.arange(len(count)), count)
    local = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    ii = first[owner, 0] + local // np.maximum(size[owner, 1], 1)
    jj = first[owner, 1] + local % np.maximum(size[owner, 1], 1)
    lo = origin + cell * np.stack([ii, jj], axis=-1)
    # Horizontal distance from the cell rectangle to the footprint's rectangle core, minus the
    # corner radius: <= reach means the obstacle can be within reach of the cell.
    near = _rect_gap(lo, lo + cell, core_lo[owner], core_hi[owner]) - r[owner] <= reach
    cell_of, owner = ii[near] * ny + jj[near], owner[near]
    order = np.lexsort((owner, cell_of))
    start = np.zeros(nx * ny + 1, dtype=np.intp)
    np.cumsum(np.bincount(cell_of, minlength=nx * ny), out=start[1:])
    return start, owner[order].astype(np.intp)


def _rect_gap(lo: np.ndarray, hi: np.ndarray, olo: np.ndarray, ohi: np.ndarray) -> np.ndarray:
    """Distance between axis-aligned rectangles ``[lo, hi]`` and ``[olo, ohi]`` (0 if they meet)."""
    gap = np.maximum(np.maximum(olo - hi, lo - ohi), 0.0)
    return np.sqrt((gap * gap).sum(axis=-1))

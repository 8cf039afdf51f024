"""Baseline Polyline: a deterministic raw global planner (3D grid A*) for one scenario.

The planner returns a jagged, collision-free polyline from ``scenario.start`` to
``scenario.goal``, the raw track that the smoothers start from. When the straight segment
from start to goal keeps ``buffer + margin_m`` from every obstacle (checked as the edges
below), that segment, split by ``max_spacing_m``, is the track: the shortest path, which a
grid can only approximate (a 20 m grid turned a clear 20 m hop into a 37 m zig-zag). It is
decided before any cache is consulted. Otherwise the planner works in six steps:

1. **Grid.** Cell centres of a regular grid of pitch ``resolution_m`` inside the airspace
   bounds. Each cell gets its clearance, the exact signed distance of its centre to the
   nearest obstacle surface (:class:`ObstacleField`), stored up to a cap of
   ``buffer + margin + 3 * resolution`` (a lower bound beyond it). It is computed vectorised,
   obstacle by obstacle, on the block of cells within reach of that obstacle. A cell is *free*
   when its clearance is at least ``buffer + margin_m``.
2. **Edge safety.** Every edge between two free neighbour cells is classified before the
   search, obstacle by obstacle and vectorised over the block. Each obstacle's signed distance
   ``f`` is convex (the obstacles are convex) and 1-Lipschitz, so on an edge of length ``l``
   ``f >= (f(u) + f(v) - l) / 2``, and ``f`` also lies above the secants through the
   neighbouring grid points on the same grid line, extended over the edge. An edge whose bound
   is ``>= buffer`` for every obstacle is certainly safe (this covers e.g. every edge parallel
   to a wall face, however narrow the gap). The remaining edges are checked exactly against
   that obstacle by bisection: midpoint distances are computed and the halves re-tested until
   every piece passes the Lipschitz bound (safe), a point has ``f < buffer`` (unsafe), or a
   piece shorter than ``edge_check_m`` is still undecided (unsafe). So every edge keeping
   ``>= buffer + edge_check_m / 2`` is accepted, and none with a point closer than ``buffer``.
   Unsafe edges are stored as bits per cell.
3. **Search.** A* over free cells and safe edges, 26-connected, edge cost = Euclidean length
   (m), Euclidean heuristic (consistent, so the path is a shortest one on the grid graph), ties
   broken by smaller heuristic, then smaller flat cell index; compiled, on a binary heap (the
   keys are distinct, so the order and the path are those of any priority queue). The exact
   start and goal are linked to free cells within ``connect_radius_cells`` pitches by
   segments checked the same way (against all obstacles). When no resolution gives a path
   and the start or goal lies within ``margin_m + edge_check_m`` of the buffer (from a point
   on it no such segment can be certified, nor from one a millimetre outside, in general),
   the search is repeated with that point first stepping straight out from its nearest
   obstacle to that clearance, along a segment that keeps the buffer by convexity
   (:func:`_escape`).
4. **Retry.** With no path at ``resolution_m``, the search is repeated at half the pitch, down
   to ``min_resolution_m``.
5. **Narrow passages.** Still without a path, the pitches are tried again with the grid's
   components (over safe edges) joined through gaps that may hold no free cell: between two
   obstacles (``2 * buffer < gap < 2 * (buffer + margin_m + pitch)``) or between an obstacle
   and a wall of the airspace (``buffer < gap < buffer + margin_m + pitch``). Each is
   crossed by a straight segment through its middle (or across its facing region, where a
   third obstacle plugs the middle), along each of the two axes most nearly perpendicular to
   it, out to where the clearance reaches ``buffer + margin_m + pitch``, checked exactly like
   an edge (:func:`_passages`). A shortest route over such segments and the grid is searched
   (:func:`_route_via_passages`); then :class:`PlanningError` is raised.
6. **Waypoints.** Intermediate collinear grid vertices are removed (direction changes are
   kept; no line-of-sight shortcutting, no smoothing), then segments longer than
   ``max_spacing_m`` are split into equal pieces.

Because the airspace is a box (convex) and all vertices lie inside it, every segment does too.
Results are cached by scenario content (not name): in memory and on disk, see
:func:`plan_path`.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import heapq
import io
import itertools
import json
import logging
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from uav_spline_env.io import obstacle_to_dict, write_bytes_atomic
from uav_spline_env.world import Box, Cylinder, Obstacle, ObstacleField, Scenario

__all__ = [
    "PlannerConfig",
    "PlanningError",
    "cache_dir",
    "cache_key",
    "clear_memory_cache",
    "densify",
    "plan_path",
    "raw_waypoints",
]

logger = logging.getLogger(__name__)

#: Bump when the algorithm changes, so stale disk-cache entries are not reused.
PLANNER_VERSION = 1

#: Environment variable overriding the default disk-cache directory.
CACHE_ENV_VAR = "UAV_SPLINE_CACHE_DIR"
DEFAULT_CACHE_DIR = Path("~/.cache/uav_spline_env/plans")

# Tiny safety slack against floating-point rounding in the clearance tests, m.
_EPS = 1e-9
# Most points evaluated at once when building the clearance grid (bounds memory).
_CHUNK_POINTS = 1 << 20


@dataclass(frozen=True)
class PlannerConfig:
    """Knobs of the Baseline Polyline planner.

    Parameters
    ----------
    resolution_m : float
        Grid pitch, m (default 20).
    min_resolution_m : float
        Finest pitch tried when no path exists at ``resolution_m`` (halving each time), m
        (default 5). An airspace too large for ``max_cells`` at ``resolution_m`` starts from
        the first doubling of it that fits.
    margin_m : float
        A cell is free when its centre clearance is ``>= buffer + margin_m``, m (default 0.5).
    edge_check_m : float
        Length below which an undecided piece of an edge is treated as unsafe in the exact
        bisection check, m (default 0.25): edges with clearance ``>= buffer + edge_check_m / 2``
        everywhere are accepted.
    connect_radius_cells : float
        The exact start / goal is linked to free cells within this many pitches, (default 2).
    max_spacing_m : float
        Longer segments of the thinned polyline are split into equal pieces, m (default 100).
    max_cells : int
        Grids with more cells are skipped (memory guard; default 20 million).
    use_cache : bool
        Use the in-memory and on-disk plan caches (default True). Not part of the cache key.
    cache_dir : str or None
        Disk-cache directory; ``None`` means ``$UAV_SPLINE_CACHE_DIR`` if set, else
        ``~/.cache/uav_spline_env/plans``. Not part of the cache key.
    """

    resolution_m: float = 20.0
    min_resolution_m: float = 5.0
    margin_m: float = 0.5
    edge_check_m: float = 0.25
    connect_radius_cells: float = 2.0
    max_spacing_m: float = 100.0
    max_cells: int = 20_000_000
    use_cache: bool = True
    cache_dir: str | None = None

    def __post_init__(self) -> None:
        for name in ("resolution_m", "min_resolution_m", "edge_check_m", "max_spacing_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"PlannerConfig.{name} must be a finite number > 0, got {value!r}")
        if not (math.isfinite(self.margin_m) and self.margin_m >= 0):
            raise ValueError(f"PlannerConfig.margin_m must be >= 0, got {self.margin_m!r}")
        if not self.connect_radius_cells >= 1:
            raise ValueError(
                "PlannerConfig.connect_radius_cells must be >= 1, "
                f"got {self.connect_radius_cells!r}"
            )
        if self.max_cells < 1:
            raise ValueError(f"PlannerConfig.max_cells must be >= 1, got {self.max_cells!r}")


class PlanningError(ValueError):
    """No collision-free polyline from start to goal could be found."""


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------

_MEMORY_CACHE: dict[str, np.ndarray] = {}


def plan_path(scenario: Scenario, config: PlannerConfig = PlannerConfig()) -> np.ndarray:
    """Plan the raw jagged polyline from start to goal.

    Parameters
    ----------
    scenario : Scenario
        The problem; its ``waypoints`` are ignored here (see :func:`raw_waypoints`).
    config : PlannerConfig

    Returns
    -------
    ndarray, shape (W, 3)
        Waypoints ``(x, y, z)``, m, ``W >= 2``; row 0 equals ``scenario.start`` and the last row
        ``scenario.goal`` exactly. Every segment keeps ``>= scenario.buffer`` from every
        obstacle surface and stays inside the bounds. A fresh copy on every call.

    Raises
    ------
    PlanningError
        If start or goal violates the buffer or lies outside the bounds, or no path exists down
        to ``config.min_resolution_m``.

    Notes
    -----
    Results are cached under a SHA-256 of the scenario content (bounds, start, goal, buffer,
    obstacles) and the planning knobs of ``config``: in a process-wide dict and, unless the
    directory cannot be created, as ``<key>.npy`` in the disk-cache directory (written
    atomically).
    """
    ends = _endpoints(scenario)
    direct = _line_of_sight(scenario, config, ends)
    if direct is not None:
        return direct
    if not config.use_cache:
        return _plan_uncached(scenario, config, ends)
    key = cache_key(scenario, config)
    hit = _MEMORY_CACHE.get(key)
    if hit is not None:
        logger.debug("plan cache hit (memory) for %s", scenario.name)
        return hit.copy()
    directory = _usable_cache_dir(config)
    path = directory / f"{key}.npy" if directory is not None else None
    if path is not None:
        hit = _load_cached(path, scenario)
        if hit is not None:
            logger.debug("plan cache hit (disk) for %s: %s", scenario.name, path)
            _MEMORY_CACHE[key] = hit
            return hit.copy()
    hit = _packaged_plans().get(key)
    if hit is not None:
        logger.debug("plan cache hit (packaged) for %s", scenario.name)
        _MEMORY_CACHE[key] = hit
        return hit.copy()
    result = _plan_uncached(scenario, config, ends)
    _MEMORY_CACHE[key] = result.copy()
    if path is not None:
        _store_cached(path, result)
    return result


#: Plans shipped with the package for the built-in scenarios (the env's scenario bank and the
#: suites), keyed like the disk cache, so a fresh install does not replan them. Rebuilt by
#: ``python -m uav_spline_env.planner --package``; a stale entry simply never matches a key.
PACKAGED_PLANS = Path(__file__).resolve().with_name("data") / "plans.npz"


@functools.lru_cache(maxsize=1)
def _packaged_plans() -> dict[str, np.ndarray]:
    try:
        with np.load(PACKAGED_PLANS) as data:
            keys, ends, points = data["keys"], data["ends"], data["points"]
    except (OSError, ValueError, KeyError) as exc:
        logger.debug("no packaged plans (%s)", exc)
        return {}
    starts = np.r_[0, ends[:-1]]
    return {str(k): points[a:b] for k, a, b in zip(keys, starts, ends, strict=True)}


def write_packaged_plans(scenarios, path: Path = PACKAGED_PLANS) -> int:
    """Plan ``scenarios`` with the default config and store them as the packaged plans.

    One file of three arrays (a member per plan would make loading slow): ``keys`` (cache
    keys), ``ends`` (cumulative waypoint counts) and ``points`` (all plans stacked, m).
    """
    config = PlannerConfig()
    plans = {cache_key(s, config): plan_path(s, config) for s in scenarios}
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        keys=np.array(list(plans)),
        ends=np.cumsum([len(v) for v in plans.values()]),
        points=np.concatenate(list(plans.values())),
    )
    write_bytes_atomic(path, buf.getvalue())
    return len(plans)


def raw_waypoints(scenario: Scenario, config: PlannerConfig = PlannerConfig()) -> np.ndarray:
    """The raw track of a scenario: its own waypoints if it has them, else the planned one.

    Parameters
    ----------
    scenario : Scenario
    config : PlannerConfig
        Used only when ``scenario.waypoints`` is ``None``.

    Returns
    -------
    ndarray, shape (W, 3)
        ``np.asarray(scenario.waypoints, dtype=float)`` when present (as in the file, not
        checked), else the cached :func:`plan_path` result, m.
    """
    if scenario.waypoints is not None:
        return np.asarray(scenario.waypoints, dtype=float)
    return plan_path(scenario, config)


def cache_key(scenario: Scenario, config: PlannerConfig) -> str:
    """SHA-256 hex digest of the scenario content and planning knobs (not the name)."""
    knobs = dataclasses.asdict(config)
    knobs.pop("use_cache")
    knobs.pop("cache_dir")
    payload = {
        "version": PLANNER_VERSION,
        "bounds": [[float(v) for v in axis] for axis in scenario.bounds],
        "start": [float(v) for v in scenario.start],
        "goal": [float(v) for v in scenario.goal],
        "buffer": float(scenario.buffer),
        "obstacles": [obstacle_to_dict(o) for o in scenario.obstacles],
        "config": knobs,
    }
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def cache_dir(config: PlannerConfig = PlannerConfig()) -> Path:
    """The disk-cache directory that ``config`` selects (it may not exist yet)."""
    if config.cache_dir is not None:
        return Path(config.cache_dir).expanduser()
    env = os.environ.get(CACHE_ENV_VAR)
    if env:
        return Path(env).expanduser()
    return DEFAULT_CACHE_DIR.expanduser()


def clear_memory_cache() -> None:
    """Forget all plans cached in memory (the disk cache is left alone)."""
    _MEMORY_CACHE.clear()


# --------------------------------------------------------------------------------------------
# Caching helpers
# --------------------------------------------------------------------------------------------


def _usable_cache_dir(config: PlannerConfig) -> Path | None:
    directory = cache_dir(config)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        logger.warning("plan disk cache disabled: cannot create %s (%s)", directory, exc)
        return None
    return directory


def _load_cached(path: Path, scenario: Scenario) -> np.ndarray | None:
    if not path.is_file():
        return None
    try:
        arr = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        logger.warning("ignoring unreadable plan cache file %s (%s)", path, exc)
        return None
    ok = (
        arr.ndim == 2
        and arr.shape[0] >= 2
        and arr.shape[1] == 3
        and arr.dtype == np.float64
        and np.array_equal(arr[0], np.asarray(scenario.start, dtype=float))
        and np.array_equal(arr[-1], np.asarray(scenario.goal, dtype=float))
    )
    if not ok:
        logger.warning("ignoring malformed plan cache file %s", path)
        return None
    return arr


def _store_cached(path: Path, arr: np.ndarray) -> None:
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=False)
    try:
        write_bytes_atomic(path, buf.getvalue())
    except OSError as exc:  # a cache: the plan is still returned
        logger.warning("could not write plan cache file %s (%s)", path, exc)


# --------------------------------------------------------------------------------------------
# Planning
# --------------------------------------------------------------------------------------------

# The 26 neighbour steps (di, dj, dk), in a fixed order; bit n of a cell's edge mask refers to
# the edge from that cell along _STEPS[n].
_STEPS = tuple(s for s in itertools.product((-1, 0, 1), repeat=3) if s != (0, 0, 0))
# The 13 directions with a positive first non-zero component: (step, its index, reverse index).
_HALF_STEPS = tuple(
    (d, n, _STEPS.index(tuple(-c for c in d)))
    for n, d in enumerate(_STEPS)
    if next(c for c in d if c != 0) > 0
)


@dataclass
class _Grid:
    """A padded cell-centre grid; flat index ``(i * sy + j) * sz + k`` over the padded shape.

    Padded indices ``1 .. n`` of each axis are real cells; index ``0`` and ``n + 1`` are a
    blocked border, so the 26 neighbour offsets never wrap around.
    """

    pitch: float
    axes: tuple[np.ndarray, np.ndarray, np.ndarray]  # padded coordinates per axis, m
    shape: tuple[int, int, int]  # padded shape
    clearance: np.ndarray  # (N,) float, m; lower bound (exact below the cap); -inf on the border
    free: np.ndarray  # (N,) bool
    blocked: np.ndarray  # (N,) uint32; bit n set: the edge along _STEPS[n] is unsafe

    def coords(self, flat: np.ndarray) -> np.ndarray:
        """Cell-centre coordinates ``(k, 3)``, m, of flat indices ``(k,)``."""
        _, sy, sz = self.shape
        flat = np.asarray(flat, dtype=np.int64)
        i, rest = np.divmod(flat, sy * sz)
        j, k = np.divmod(rest, sz)
        return np.stack([self.axes[0][i], self.axes[1][j], self.axes[2][k]], axis=-1)


def _axis_centres(lo: float, hi: float, pitch: float) -> np.ndarray:
    """Cell centres along one axis, spacing ``pitch``, centred in ``[lo, hi]``; ``(n,)``, m."""
    length = hi - lo
    n = _axis_count(length, pitch)
    offset = 0.5 * (length - (n - 1) * pitch)
    return lo + offset + pitch * np.arange(n, dtype=float)


def _obstacle_aabb(o: Obstacle) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(o, Cylinder):
        cx, cy = o.center
        lo = np.array([cx - o.radius, cy - o.radius, o.z[0]], dtype=float)
        hi = np.array([cx + o.radius, cy + o.radius, o.z[1]], dtype=float)
        return lo, hi
    return np.asarray(o.min, dtype=float), np.asarray(o.max, dtype=float)


def _block_unsafe_edges(
    field: ObstacleField,
    dist: np.ndarray,
    origin: tuple[int, int, int],
    grid_axes: tuple[np.ndarray, np.ndarray, np.ndarray],
    free: np.ndarray,
    pitch: float,
    buffer: float,
    min_len: float,
    blocked: np.ndarray,
) -> None:
    """Set the blocked bits of free-to-free edges in a block that pass too close to an obstacle.

    The signed distance ``f`` of a convex obstacle is convex and 1-Lipschitz. On the edge
    ``u -> u + d`` (parameter ``t`` in ``[0, 1]``, length ``l``) it is bounded below by the
    Lipschitz cones, giving ``(f(u) + f(u + d) - l) / 2``, and by the secants through the
    neighbouring grid points ``u - d, u`` and ``u + d, u + 2d`` extended over the edge. Edges
    with a bound ``>= buffer`` are certified at once (in particular every edge parallel to a
    face); the others get the exact bisection check of :func:`_segments_safe` against this
    obstacle alone. Edges leaving the block are safe with respect to this obstacle (see
    :func:`_build_grid`).

    Parameters
    ----------
    field : ObstacleField
        The one obstacle.
    dist : ndarray, shape (a, b, c)
        Its exact signed distance at the block's cell centres, m.
    origin : tuple of int
        Padded grid index of ``dist[0, 0, 0]``.
    grid_axes : tuple of ndarray
        Padded cell-centre coordinates per axis, m.
    free : ndarray of bool, shape (padded grid shape)
    pitch : float
        Grid pitch, m.
    buffer : float
        Required clearance, m.
    min_len : float
        Resolution of the exact check, m.
    blocked : ndarray of uint32, shape (padded grid shape)
        Bit ``n`` of a cell: its edge along ``_STEPS[n]`` is unsafe. Updated in place.
    """
    need = buffer + _EPS
    a, b, c = dist.shape
    block = tuple(slice(o, o + m) for o, m in zip(origin, dist.shape, strict=True))
    # Pad by two cells so that every shift u + s * d, s in {-1, 1, 2}, is a plain slice.
    dist_p = np.pad(dist, 2, constant_values=0.0)
    inside_p = np.pad(np.ones(dist.shape, dtype=bool), 2, constant_values=False)
    free_p = np.pad(free[block], 2, constant_values=False)

    def shifted(arr: np.ndarray, d: tuple[int, int, int], s: int) -> np.ndarray:
        i, j, k = (2 + s * e for e in d)
        return arr[i : i + a, j : j + b, k : k + c]

    # All 13 directions at once for small blocks, one at a time for big ones (memory).
    groups = (
        [_HALF_STEPS]
        if dist.size * len(_HALF_STEPS) <= _CHUNK_POINTS
        else [(h,) for h in _HALF_STEPS]
    )
    for group in groups:
        dirs = [h[0] for h in group]
        length = pitch * np.sqrt((np.asarray(dirs, dtype=float) ** 2).sum(axis=-1))
        f0 = dist[None]
        f1 = np.stack([shifted(dist_p, d, 1) for d in dirs])
        lower = 0.5 * (f0 + f1 - length[:, None, None, None])
        open_ = lower < need
        open_ &= free[block][None]
        open_ &= np.stack([shifted(free_p, d, 1) for d in dirs])
        if not open_.any():
            continue
        fm = np.stack([shifted(dist_p, d, -1) for d in dirs])
        f2 = np.stack([shifted(dist_p, d, 2) for d in dirs])
        has_line = np.stack([shifted(inside_p, d, -1) & shifted(inside_p, d, 2) for d in dirs])
        slope_l = f0 - fm  # L(t) = f0 + slope_l * t, a lower bound for t >= 0
        slope_r = f2 - f1  # R(t) = f1 + slope_r * (t - 1), a lower bound for t <= 1
        at0 = np.maximum(f0, f1 - slope_r)
        at1 = np.maximum(f0 + slope_l, f1)
        denom = slope_r - slope_l  # >= 0 by convexity
        num = f0 - f1 + slope_r  # L(t) = R(t) at t = num / denom
        kink = (denom > 0) & (num > 0) & (num < denom)
        t = np.divide(num, denom, out=np.zeros_like(denom), where=kink)
        bound = np.minimum(at0, at1)
        np.minimum(bound, np.where(kink, f0 + slope_l * t, np.inf), out=bound)
        open_ &= ~(has_line & (bound >= need))
        n_dir, bi, bj, bk = np.nonzero(open_)
        if n_dir.size == 0:
            continue
        step = np.asarray(dirs, dtype=np.int64)[n_dir]  # (k, 3)
        gi, gj, gk = bi + origin[0], bj + origin[1], bk + origin[2]
        p0 = np.stack([grid_axes[0][gi], grid_axes[1][gj], grid_axes[2][gk]], axis=-1)
        hi, hj, hk = gi + step[:, 0], gj + step[:, 1], gk + step[:, 2]
        p1 = np.stack([grid_axes[0][hi], grid_axes[1][hj], grid_axes[2][hk]], axis=-1)
        ok = _segments_safe(field, p0, p1, dist[bi, bj, bk], f1[n_dir, bi, bj, bk], buffer, min_len)
        bad = ~ok
        if not bad.any():
            continue
        fwd = np.asarray([1 << h[1] for h in group], dtype=np.uint32)[n_dir[bad]]
        back = np.asarray([1 << h[2] for h in group], dtype=np.uint32)[n_dir[bad]]
        np.bitwise_or.at(blocked, (gi[bad], gj[bad], gk[bad]), fwd)
        np.bitwise_or.at(blocked, (hi[bad], hj[bad], hk[bad]), back)


def _build_grid(scenario: Scenario, pitch: float, threshold: float, min_len: float) -> _Grid:
    """Clearance grid and unsafe-edge bits at ``pitch``; free where clearance ``>= threshold``."""
    b = scenario.bounds_array
    centres = [_axis_centres(b[a, 0], b[a, 1], pitch) for a in range(3)]
    n = tuple(len(c) for c in centres)
    padded_shape = tuple(m + 2 for m in n)
    axes = tuple(np.concatenate([[c[0] - pitch], c, [c[-1] + pitch]]) for c in centres)
    # Cells farther than ``reach`` from an obstacle's bounding box have clearance > ``cap`` and
    # all their edges keep more than ``cap - sqrt(3) * pitch > buffer`` from that obstacle;
    # their clearance is stored as ``cap`` (a lower bound).
    cap = threshold + 3.0 * pitch
    reach = cap + pitch
    clear = np.full(padded_shape, cap, dtype=float)
    blocks = []
    for o in scenario.obstacles:
        lo, hi = _obstacle_aabb(o)
        sl = []
        for a in range(3):
            i0 = int(np.searchsorted(centres[a], lo[a] - reach, side="left"))
            i1 = int(np.searchsorted(centres[a], hi[a] + reach, side="right"))
            sl.append(slice(i0, i1))
        if any(s.stop <= s.start for s in sl):
            continue
        single = ObstacleField((o,))
        xs, ys, zs = (centres[a][sl[a]] for a in range(3))
        dist = np.empty((len(xs), len(ys), len(zs)))
        rows = max(1, _CHUNK_POINTS // (len(ys) * len(zs)))
        for r0 in range(0, len(xs), rows):
            pts = np.stack(np.meshgrid(xs[r0 : r0 + rows], ys, zs, indexing="ij"), axis=-1)
            dist[r0 : r0 + rows] = single.signed_distance(pts)
        origin = (sl[0].start + 1, sl[1].start + 1, sl[2].start + 1)
        block = clear[tuple(slice(o0, o0 + m) for o0, m in zip(origin, dist.shape, strict=True))]
        np.minimum(block, dist, out=block)
        blocks.append((single, dist, origin))
    for axis in range(3):  # the blocked border
        clear[(slice(None),) * axis + (0,)] = -np.inf
        clear[(slice(None),) * axis + (-1,)] = -np.inf
    free = clear >= threshold
    blocked = np.zeros(padded_shape, dtype=np.uint32)
    for single, dist, origin in blocks:
        _block_unsafe_edges(
            single, dist, origin, axes, free, pitch, scenario.buffer, min_len, blocked
        )
    return _Grid(pitch, axes, padded_shape, clear.ravel(), free.ravel(), blocked.ravel())


def _segments_safe(
    field: ObstacleField,
    p0: np.ndarray,
    p1: np.ndarray,
    c0: np.ndarray,
    c1: np.ndarray,
    buffer: float,
    min_len: float,
) -> np.ndarray:
    """Which segments keep clearance ``>= buffer`` everywhere (conservative, exact distances).

    Parameters
    ----------
    field : ObstacleField
    p0, p1 : ndarray, shape (k, 3)
        Segment ends, m.
    c0, c1 : ndarray, shape (k,)
        Clearances (or lower bounds of them) at the ends, m.
    buffer : float
        Required clearance, m.
    min_len : float
        Undecided pieces shorter than this make their segment unsafe, m.

    Returns
    -------
    ndarray of bool, shape (k,)
    """
    need = buffer + _EPS
    safe = (c0 >= need) & (c1 >= need)
    owner = np.nonzero(safe)[0]
    a, b, ca, cb = p0[owner], p1[owner], c0[owner], c1[owner]
    while owner.size:
        length = np.sqrt(((b - a) ** 2).sum(axis=-1))
        open_ = (ca + cb - length < 2.0 * need) & safe[owner]
        if not open_.any():
            break
        a, b, ca, cb = a[open_], b[open_], ca[open_], cb[open_]
        owner, length = owner[open_], length[open_]
        safe[owner[length < min_len]] = False
        keep = safe[owner]
        a, b, ca, cb, owner = a[keep], b[keep], ca[keep], cb[keep], owner[keep]
        if not owner.size:
            break
        mid = 0.5 * (a + b)
        cm = field.signed_distance(mid)
        safe[owner[cm < need]] = False
        a, b = np.concatenate([a, mid]), np.concatenate([mid, b])
        ca, cb = np.concatenate([ca, cm]), np.concatenate([cm, cb])
        owner = np.concatenate([owner, owner])
    return safe


def _endpoint_links(
    scenario: Scenario,
    grid: _Grid,
    point: np.ndarray,
    clearance: float,
    radius_cells: float,
    min_len: float,
) -> dict[int, float]:
    """Free cells within ``radius_cells`` pitches of ``point`` linked by a safe segment.

    Returns ``{flat index: segment length (m)}``.
    """
    _, sy, sz = grid.shape
    reach = int(math.ceil(radius_cells))
    ranges = []
    for a in range(3):
        axis = grid.axes[a][1:-1]
        centre = int(np.searchsorted(axis, point[a]))  # real index of the first centre >= point
        lo = max(0, centre - reach - 1)
        hi = min(len(axis), centre + reach + 1)
        ranges.append(np.arange(lo, hi) + 1)  # padded indices
    ii, jj, kk = np.meshgrid(*ranges, indexing="ij")
    flat = ((ii * sy + jj) * sz + kk).ravel()
    flat = flat[grid.free[flat]]
    if flat.size == 0:
        return {}
    pts = grid.coords(flat)
    dist = np.sqrt(((pts - point) ** 2).sum(axis=-1))
    near = dist <= radius_cells * grid.pitch + 1e-9
    flat, pts, dist = flat[near], pts[near], dist[near]
    ok = _segments_safe(
        scenario.field,
        np.broadcast_to(point, pts.shape).copy(),
        pts,
        np.full(len(flat), clearance),
        grid.clearance[flat],
        scenario.buffer,
        min_len,
    )
    return {int(f): float(d) for f, d, good in zip(flat, dist, ok, strict=True) if good}


def _step_offsets(grid: _Grid) -> np.ndarray:
    """Flat-index offsets of the 26 neighbours, in :data:`_STEPS` order, ``(26,)`` int64."""
    _, sy, sz = grid.shape
    return np.array([(di * sy + dj) * sz + dk for di, dj, dk in _STEPS], dtype=np.int64)


def _components(grid: _Grid) -> np.ndarray:
    """Labels ``(N,)`` of the free cells' components over safe edges (0 on other cells): two
    cells share a label exactly when a grid path joins them."""
    if grid.free.size >= 2**31:  # the kernel's int32 queue (max_cells keeps far below)
        raise ValueError(f"a grid of {grid.free.size} cells is too large to label")
    return _components_kernel(grid.free, grid.blocked, _step_offsets(grid))


@njit(cache=True)
def _components_kernel(free, blocked, offsets):
    """Breadth-first labelling of :func:`_components` (the blocked bits are symmetric)."""
    labels = np.zeros(free.size, dtype=np.int32)
    queue = np.empty(free.size, dtype=np.int32)
    current = 0
    for seed in range(free.size):
        if not free[seed] or labels[seed]:
            continue
        current += 1
        labels[seed] = current
        queue[0] = seed
        head, tail = 0, 1
        while head < tail:
            u = queue[head]
            head += 1
            bits = blocked[u]
            for d in range(offsets.size):
                v = u + offsets[d]
                if free[v] and not labels[v] and not (bits >> d) & 1:
                    labels[v] = current
                    queue[tail] = v
                    tail += 1
    return labels


def _astar(
    grid: _Grid,
    goal: np.ndarray,
    start_links: dict[int, float],
    goal_links: dict[int, float],
) -> list[int] | None:
    """Grid A* from the start links to the goal links, 26-connected, Euclidean heuristic.

    Parameters
    ----------
    grid : _Grid
        Free cells and unsafe-edge bits.
    goal : ndarray, shape (3,)
        Exact goal, m (the heuristic target).
    start_links, goal_links : dict of int to float
        Cells linked to the exact start / goal, with the segment length, m.

    Returns
    -------
    list of int or None
        Flat cell indices from the first to the last cell of the path, or ``None``.

    Notes
    -----
    The search runs compiled (:func:`_astar_kernel`). Its queue keys ``(f, h, cell)`` are all
    distinct (a cell is queued again only with a smaller ``g``), so any priority queue pops
    them in the same order: the expansion order, and the path, are fixed by the keys alone.
    """
    offsets = _step_offsets(grid)
    lengths = np.array([grid.pitch * math.sqrt(di * di + dj * dj + dk * dk)
                        for di, dj, dk in _STEPS])
    hx = (grid.axes[0] - goal[0])[:, None, None] ** 2
    hy = (grid.axes[1] - goal[1])[None, :, None] ** 2
    hz = (grid.axes[2] - goal[2])[None, None, :] ** 2
    heur = np.sqrt(hx + hy + hz).ravel()
    starts = np.array(sorted(start_links), dtype=np.int64)
    goals = np.array(sorted(goal_links), dtype=np.int64)
    path, expanded = _astar_kernel(
        grid.free, grid.blocked, heur, offsets, lengths,
        starts, np.array([start_links[c] for c in starts.tolist()], dtype=float),
        goals, np.array([goal_links[c] for c in goals.tolist()], dtype=float),
    )
    logger.debug("A* expanded %d cells%s", expanded, "" if path.size else ", no path")
    return path.tolist() if path.size else None


@njit(cache=True, inline="always")
def _before(keys, i, f, h, c):
    """Whether queue entry ``i`` (a row ``(f, h, cell)`` of ``keys``) orders before key
    ``(f, h, c)``, lexicographically."""
    if keys[i, 0] != f:
        return keys[i, 0] < f
    if keys[i, 1] != h:
        return keys[i, 1] < h
    return keys[i, 2] < c


@njit(cache=True, inline="always")
def _heap_push(keys, size, f, h, c):
    """Queue key ``(f, h, c)`` on the binary heap in the first ``size`` rows of ``keys``
    ``(capacity, 3)``; returns ``keys`` (doubled when full) and the new size."""
    if size == keys.shape[0]:
        keys = np.concatenate((keys, np.empty_like(keys)))
    k = size
    while k > 0:
        up = (k - 1) // 2
        if _before(keys, up, f, h, c):
            break
        keys[k] = keys[up]
        k = up
    keys[k, 0], keys[k, 1], keys[k, 2] = f, h, c
    return keys, size + 1


@njit(cache=True, inline="always")
def _heap_pop(keys, size):
    """Remove the least key of the heap; returns its cell and the new size."""
    top = np.int64(keys[0, 2])
    size -= 1
    f, h, c = keys[size, 0], keys[size, 1], keys[size, 2]
    k = 0
    while True:
        child = 2 * k + 1
        if child >= size:
            break
        if child + 1 < size and not _before(keys, child, keys[child + 1, 0],
                                            keys[child + 1, 1], keys[child + 1, 2]):
            child += 1
        if not _before(keys, child, f, h, c):
            break
        keys[k] = keys[child]
        k = child
    keys[k, 0], keys[k, 1], keys[k, 2] = f, h, c
    return top, size


@njit(cache=True)
def _astar_kernel(free, blocked, heur, offsets, lengths, starts, start_g, goals, goal_len):
    """The search of :func:`_astar` on flat arrays: ``(path cells (k,) int64, expanded)``,
    an empty path when there is none. The queue's rows are ``(f, h, cell)``, the cell as a
    float (exact below 2**53); cell ``-1`` is the goal, queued at ``g + link`` when a
    goal-linked cell (``goals``, sorted) is expanded."""
    state = free.astype(np.uint8)  # 1 = free and not yet expanded
    g = np.full(free.size, np.inf)
    parent = np.full(free.size, -1, dtype=np.int64)
    keys = np.empty((1024, 3))
    size = 0
    for s in range(starts.size):
        cell = starts[s]
        g[cell] = start_g[s]
        keys, size = _heap_push(keys, size, g[cell] + heur[cell], heur[cell], float(cell))
    best_goal = np.inf
    goal_parent = -1
    expanded = 0
    while size:
        u, size = _heap_pop(keys, size)
        if u == -1:
            count, c = 1, goal_parent
            while parent[c] != -1:
                c = parent[c]
                count += 1
            path = np.empty(count, dtype=np.int64)
            c = goal_parent
            for m in range(count - 1, -1, -1):
                path[m] = c
                c = parent[c]
            return path, expanded
        if not state[u]:
            continue
        state[u] = 0
        expanded += 1
        gu = g[u]
        at = np.searchsorted(goals, u)
        if at < goals.size and goals[at] == u and gu + goal_len[at] < best_goal:
            best_goal = gu + goal_len[at]
            goal_parent = u
            keys, size = _heap_push(keys, size, best_goal, 0.0, -1.0)
        bits = blocked[u]
        for d in range(offsets.size):
            v = u + offsets[d]
            if not state[v] or (bits >> d) & 1:
                continue
            gv = gu + lengths[d]
            if gv < g[v]:
                g[v] = gv
                parent[v] = u
                keys, size = _heap_push(keys, size, gv + heur[v], heur[v], float(v))
    return np.empty(0, dtype=np.int64), expanded


def _labels_of(labels: np.ndarray, links: dict[int, float]) -> set[int]:
    """The components (:func:`_components` labels) of the linked cells."""
    return {int(labels[c]) for c in links}


def _connected(
    grid: _Grid, start_links: dict[int, float], goal_links: dict[int, float]
) -> bool:
    """Whether a start cell shares a component (:func:`_components`) with a goal cell: a
    hopeless search at this resolution is skipped without expanding the whole reachable
    region (the search finds a path exactly when this holds)."""
    labels = _components(grid)
    return bool(_labels_of(labels, start_links) & _labels_of(labels, goal_links))


def _thin(grid: _Grid, path: list[int]) -> np.ndarray:
    """Cell-centre coordinates ``(m, 3)`` of the path with collinear interior cells removed."""
    cells = np.asarray(path, dtype=np.int64)
    if len(cells) > 2:
        _, sy, sz = grid.shape
        i, rest = np.divmod(cells, sy * sz)
        j, k = np.divmod(rest, sz)
        d = np.diff(np.stack([i, j, k], axis=-1), axis=0)
        turn = np.any(d[1:] != d[:-1], axis=-1)
        keep = np.concatenate([[True], turn, [True]])
        cells = cells[keep]
    return grid.coords(cells)


#: Most waypoints :func:`densify` makes (the paper's airspace needs a few hundred).
MAX_WAYPOINTS = 100_000


def densify(points: np.ndarray, max_spacing: float) -> np.ndarray:
    """Split segments longer than ``max_spacing`` into equal pieces; ``(m, 3)`` -> ``(W, 3)``.

    Raises
    ------
    PlanningError
        Splitting would take the track past :data:`MAX_WAYPOINTS` (an airspace of many
        km); a track that already has more points is left as it is.
    """
    lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
    # Floats until checked: an astronomic track's count overflows an int.
    counts = np.maximum(1.0, np.ceil(lengths / max_spacing - 1e-9))
    total = counts.sum() + 1
    if total > max(MAX_WAYPOINTS, len(points)):
        raise PlanningError(
            f"a {lengths.sum():.6g} m track needs {total:.4g} waypoints at "
            f"max_spacing_m={max_spacing:g}, more than {MAX_WAYPOINTS}"
        )
    out = [points[:1]]
    for (a, b), pieces in zip(itertools.pairwise(points), counts.astype(int), strict=True):
        t = np.arange(1, pieces + 1, dtype=float)[:, None] / pieces
        seg = a + t * (b - a)
        seg[-1] = b
        out.append(seg)
    return np.concatenate(out, axis=0)


def _check_endpoint(scenario: Scenario, label: str, point: np.ndarray) -> float:
    if not np.all(np.isfinite(point)) or scenario.bounds_distance(point) < 0:
        raise PlanningError(
            f"{scenario.name}: {label} {tuple(point.tolist())} lies outside the airspace bounds"
        )
    clearance = float(scenario.signed_distance(point))
    if clearance < scenario.buffer:
        raise PlanningError(
            f"{scenario.name}: {label} {tuple(point.tolist())} has clearance {clearance:.6g} m, "
            f"less than the buffer ({scenario.buffer:g} m)"
        )
    return clearance


def _escape(scenario: Scenario, point: np.ndarray, clearance: float,
            target: float) -> np.ndarray | None:
    """A point at clearance ``target`` straight out from the obstacle nearest ``point``.

    For a start or goal on (or just outside) the buffer, from which no certified segment
    reaches a free cell. The step follows the nearest obstacle's outward normal for
    ``target - clearance``, its end clipped into the airspace (a box, so the segment stays
    inside; the clip may only remove rounding). The normals are taken a micrometre inside the
    airspace, ``q``: on the floor beside a tower's rim the normal at the point itself may
    point into the floor. The segment keeps the buffer and ends at ``target`` by convexity:
    every obstacle's signed distance lies above its tangent plane at ``q``, an affine bound
    that is checked at both ends of the step; obstacles farther than ``target`` plus the
    step's length cannot come nearer (1-Lipschitz).

    Returns
    -------
    ndarray, shape (3,), or None
        ``None`` when ``clearance >= target``, or when the bound lets an obstacle come closer
        than the buffer along the step or than ``target`` at its end.
    """
    length = target - clearance
    if not length > 0:
        return None
    lo, hi = scenario.bounds_array.T
    q = np.clip(point, lo + 1e-6, hi - 1e-6)
    _, grad = scenario.field.signed_distance_and_gradient(q[None])
    out = np.clip(point + length * grad[0], lo, hi)
    dist = scenario.field.distances(point)
    for j in np.flatnonzero(dist < target + length):
        own = ObstacleField([scenario.obstacles[scenario.field.order[j]]])
        d_q, g_q = own.signed_distance_and_gradient(q[None])
        # The tangent plane at q, at the step's two ends (an affine bound: its least there).
        if (d_q[0] + g_q[0] @ (point - q) < scenario.buffer - 1e-9
                or d_q[0] + g_q[0] @ (out - q) < target - 1e-9):
            return None
    return out


#: Alternating projections stop when the nearest point moves less than this, m.
_PROJECTION_TOL = 1e-9
_PROJECTION_ITERATIONS = 200


def _project(o: Obstacle, p: np.ndarray) -> np.ndarray:
    """The point of obstacle ``o`` nearest ``p`` (``p`` itself when inside), shape (3,)."""
    if isinstance(o, Cylinder):
        centre = np.asarray(o.center, dtype=float)
        v = p[:2] - centre
        rho = math.hypot(v[0], v[1])
        xy = centre + v * (o.radius / rho) if rho > o.radius else p[:2]
        return np.array([xy[0], xy[1], min(max(p[2], o.z[0]), o.z[1])])
    return np.clip(p, o.min, o.max)


def _nearest_points(a: Obstacle, b: Obstacle) -> tuple[np.ndarray, np.ndarray]:
    """Nearest points of two obstacles, ``(3,)`` each, by alternating projections (which
    converge for convex sets). Two boxes apart along one axis face each other over a
    rectangle; their pair is taken at its centre, the middle of the gap."""
    lo_a, hi_a = _obstacle_aabb(a)
    lo_b, hi_b = _obstacle_aabb(b)
    apart = np.maximum(lo_b - hi_a, lo_a - hi_b) > 0
    if isinstance(a, Box) and isinstance(b, Box) and apart.sum() == 1:
        middle = 0.5 * (np.maximum(lo_a, lo_b) + np.minimum(hi_a, hi_b))
        return _project(a, middle), _project(b, middle)
    pa = _project(a, 0.5 * (lo_b + hi_b))
    for _ in range(_PROJECTION_ITERATIONS):
        nxt = _project(a, _project(b, pa))
        moved = float(np.abs(nxt - pa).max())
        pa = nxt
        if moved < _PROJECTION_TOL:
            break
    return pa, _project(b, pa)


#: Where across a gap's facing region a crossing is tried, after its middle (fractions of the
#: region's extent): a third obstacle may plug the middle of a slot, a lintel top a door.
_CROSSING_OFFSETS = (0.25, 0.75, 0.1, 0.9)


#: A gap: its middle, unit normal, facing region (lo, hi) and both sides' bounding box (lo, hi).
Gap = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _gaps(
    scenario: Scenario, aabbs: tuple[np.ndarray, np.ndarray], threshold: float, pitch: float
) -> list[Gap]:
    """Gaps that a grid at ``pitch`` may not resolve: between two obstacles, or between an
    obstacle and a wall of the airspace, in obstacle order; :func:`_crossings` crosses them.
    ``aabbs`` are the obstacles' bounding boxes (:func:`_aabbs`).

    A gap between two obstacles whose nearest points lie ``g`` apart,
    ``2 * buffer < g < 2 * (threshold + pitch)``, may hold no free cell; so may one of
    ``buffer < g < threshold + pitch`` between an obstacle and the airspace's wall (the track
    may run along the wall; the grid's cells lie inside it). Through its middle (beside a
    wall, midway across the band that keeps the buffer), a line runs along each of the two
    coordinate axes most nearly perpendicular to the gap, both ways, to the first point (a
    quarter pitch apart) inside the airspace with clearance ``>= threshold + pitch``, from
    which free cells are in reach (1-Lipschitz). The first such segment that keeps
    ``buffer`` from every obstacle (:func:`_segments_safe`) is kept, trying the middle of the
    gap and then points across its facing region (the two bounding boxes' overlap, or the
    obstacle's footprint beside the wall;
    :data:`_CROSSING_OFFSETS`).
    """
    obstacles = scenario.obstacles
    box_lo, box_hi = aabbs
    bounds = scenario.bounds_array
    widest = 2.0 * (threshold + pitch)
    gaps: list[Gap] = []
    for i in range(len(obstacles)):
        # Bounding boxes at least as near as the widest gap (their distance is a lower bound).
        sep = np.maximum(np.maximum(box_lo[i + 1:] - box_hi[i], box_lo[i] - box_hi[i + 1:]), 0.0)
        for j in i + 1 + np.flatnonzero((sep * sep).sum(axis=1) < widest * widest):
            pa, pb = _nearest_points(obstacles[i], obstacles[j])
            gap = float(np.linalg.norm(pb - pa))
            if 2.0 * (scenario.buffer + _EPS) < gap < widest:
                face_lo = np.maximum(box_lo[i], box_lo[j])
                face_hi = np.minimum(box_hi[i], box_hi[j])
                gaps.append((0.5 * (pa + pb), (pb - pa) / gap, face_lo, face_hi,
                             np.minimum(box_lo[i], box_lo[j]), np.maximum(box_hi[i], box_hi[j])))
        for axis, side in itertools.product(range(3), (0, 1)):
            # The wall's distance from an axis-aligned box or a vertical cylinder is its
            # bounding box's.
            wall = bounds[axis, side]
            gap = box_lo[i, axis] - wall if side == 0 else wall - box_hi[i, axis]
            if scenario.buffer + _EPS < gap < 0.5 * widest:
                normal = np.eye(3)[axis] * (1.0 if side == 0 else -1.0)
                # Midway across the band that keeps the buffer, not on the wall itself: a
                # smoother gets room on both sides.
                face_lo, face_hi = box_lo[i].copy(), box_hi[i].copy()
                face_lo[axis] = face_hi[axis] = wall + normal[axis] * 0.5 * (gap - scenario.buffer)
                gaps.append((0.5 * (face_lo + face_hi), normal, face_lo, face_hi,
                             np.minimum(box_lo[i], face_lo), np.maximum(box_hi[i], face_hi)))
    return gaps


def _crossings(
    scenario: Scenario,
    aabbs: tuple[np.ndarray, np.ndarray],
    gap: Gap,
    threshold: float,
    pitch: float,
    min_len: float,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """The certified segments across one gap (see :func:`_gaps`), ``(end, end)``: at most one
    per direction. ``aabbs`` are the obstacles' bounding boxes (:func:`_aabbs`)."""
    centre, normal, face_lo, face_hi, union_lo, union_hi = gap
    lo, hi = scenario.bounds_array.T
    exit_level, step = threshold + pitch, 0.25 * pitch
    reach = float(np.linalg.norm(union_hi - union_lo)) + exit_level
    s = step * np.arange(1, int(math.ceil(reach / step)) + 1)
    # The lines start inside the union box and run at most reach + step from it: obstacles
    # whose bounding boxes lie farther than that plus exit_level keep more than the buffer
    # from them, and do not change the first point with exit_level either.
    box_lo, box_hi = aabbs
    far = np.maximum(np.maximum(box_lo - union_hi, union_lo - box_hi), 0.0)
    near = np.flatnonzero((far * far).sum(axis=1) < (reach + step + exit_level) ** 2)
    local = ObstacleField([scenario.obstacles[k] for k in near])
    # The facing region, flat (the centre's coordinate) where the bounding boxes do not overlap.
    empty = face_lo > face_hi
    face_lo, face_hi = np.where(empty, centre, face_lo), np.where(empty, centre, face_hi)
    out = []
    for axis in np.argsort(np.abs(normal), kind="stable")[:2]:
        d = np.eye(3)[axis] - normal[axis] * normal
        d /= np.linalg.norm(d)
        across = np.cross(normal, d)
        # The facing region's extent along ``across``, from the centre.
        corner_lo, corner_hi = across * (face_lo - centre), across * (face_hi - centre)
        ends_lo = np.minimum(corner_lo, corner_hi).sum()
        ends_hi = np.maximum(corner_lo, corner_hi).sum()
        for t in (0.0, *(ends_lo + f * (ends_hi - ends_lo) for f in _CROSSING_OFFSETS)):
            pts = centre + t * across + np.array([-1.0, 1.0])[:, None, None] * s[:, None] * d
            inside = np.all((pts >= lo) & (pts <= hi), axis=-1)
            clear = local.signed_distance(pts)
            ends = []
            for way in range(2):
                # The first point out of the gap, before the line leaves the airspace or
                # meets an obstacle.
                stop = np.flatnonzero(~inside[way] | (clear[way] < scenario.buffer))
                good = np.flatnonzero(inside[way] & (clear[way] >= exit_level))
                good = good[good < (stop[0] if stop.size else len(s))]
                if good.size:
                    ends.append((pts[way, good[0]].copy(), clear[way, good[0]]))
            if len(ends) == 2:
                (e0, c0), (e1, c1) = ends
                if _segments_safe(local, e0[None], e1[None], np.array([c0]), np.array([c1]),
                                  scenario.buffer, min_len)[0]:
                    out.append((e0, e1))
                    break
    return out


def _aabbs(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Bounding boxes of the scenario's obstacles, ``(lo (n, 3), hi (n, 3))``, m."""
    boxes = [_obstacle_aabb(o) for o in scenario.obstacles]
    return (np.array([b[0] for b in boxes]).reshape(-1, 3),
            np.array([b[1] for b in boxes]).reshape(-1, 3))


def _labels_near(grid: _Grid, labels: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 margin: float) -> set[int]:
    """Components (:func:`_components`) with a cell within ``margin`` of the box ``[lo, hi]``
    (per axis)."""
    sl = tuple(slice(int(np.searchsorted(grid.axes[a], lo[a] - margin)),
                     int(np.searchsorted(grid.axes[a], hi[a] + margin, side="right")))
               for a in range(3))
    found = np.unique(labels.reshape(grid.shape)[sl])
    return set(found[found > 0].tolist())


def _route_via_passages(
    scenario: Scenario,
    config: PlannerConfig,
    grid: _Grid,
    a: np.ndarray,
    a_links: dict[int, float],
    b: np.ndarray,
    b_links: dict[int, float],
) -> np.ndarray | None:
    """Vertices ``(m, 3)`` strictly between ``a`` and ``b`` over the grid and segments across
    narrow gaps (:func:`_gaps`, :func:`_crossings`), or ``None``.

    Gaps are crossed only beside a component that ``a`` or ``b`` already reaches (through
    the grid and the crossings found so far), in rounds, each for the end with fewer such
    gaps, until the two meet; an end with no gap left beside what it reaches is sealed, and
    refused without crossing every gap of the airspace.
    A crossing is kept when its ends link to cells of two different components
    (:func:`_components`). The points are ``a``, ``b`` and the crossings' ends. Dijkstra
    finds the shortest route over them: a crossing costs its length, two points that link
    into a common component cost their distance (a lower bound of the grid path between
    them: the route is the shortest by those bounds). Each such leg is then searched by A*,
    which finds it (the component joins them).
    """
    threshold = scenario.buffer + config.margin_m
    min_len, radius, pitch = config.edge_check_m, config.connect_radius_cells, grid.pitch
    labels = _components(grid)
    points, links, across = [a, b], [a_links, b_links], {}
    component = [_labels_of(labels, lk) for lk in links]
    aabbs = _aabbs(scenario)
    gaps = _gaps(scenario, aabbs, threshold, pitch)
    # Where a gap's crossings can end and link: its bounding box, grown by the march's
    # overshoot (exit_level and a step) and the link radius.
    margin = threshold + (1.25 + radius) * pitch
    beside = [_labels_near(grid, labels, g[4], g[5], margin) for g in gaps]
    reached = [set(component[0]), set(component[1])]  # from a, from b
    pending = list(range(len(gaps)))
    while not reached[0] & reached[1]:
        ready = [[k for k in pending if beside[k] & side] for side in reached]
        if not (ready[0] and ready[1]):
            return None  # one end is sealed: no gap beside what it reaches is left to cross
        # The end with fewer gaps beside it grows first (a sealed one ends the search soon).
        ready = min(ready, key=len)
        pending = [k for k in pending if k not in set(ready)]
        for k in ready:
            for ends in _crossings(scenario, aabbs, gaps[k], threshold, pitch, min_len):
                found = [_endpoint_links(scenario, grid, e, float(scenario.signed_distance(e)),
                                         radius, min_len) for e in ends]
                joins = [_labels_of(labels, f) for f in found]
                if all(found) and not joins[0] & joins[1]:  # one that joins two components
                    n = len(points)
                    points += list(ends)
                    links += found
                    component += joins
                    across[n], across[n + 1] = n + 1, n
        for side in reached:  # what each end now reaches over the crossings kept so far
            grew = True
            while grew:
                grew = False
                for u, v in across.items():
                    if component[u] & side and not component[v] <= side:
                        side |= component[v]
                        grew = True
    n = len(points)
    # Neighbours: across a passage, or linked into a common component.
    near = [[v for v in range(n) if v != u and (across.get(u) == v or component[u] & component[v])]
            for u in range(n)]
    cost = np.linalg.norm(np.asarray(points)[:, None] - np.asarray(points)[None], axis=-1)
    dist, prev = [math.inf] * n, [-1] * n
    dist[0] = 0.0
    heap = [(0.0, 0)]
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u] or u == 1:
            continue
        for v in near[u]:
            if d + cost[u, v] < dist[v]:
                dist[v], prev[v] = d + cost[u, v], u
                heapq.heappush(heap, (dist[v], v))
    if math.isinf(dist[1]):
        return None
    route = [1]
    while route[-1] != 0:
        route.append(prev[route[-1]])
    route.reverse()
    chain = []
    for u, v in itertools.pairwise(route):
        if across.get(u) != v:
            # Within one component: A* finds a path (the components are its graph's).
            chain.append(_thin(grid, _astar(grid, points[v], links[u], links[v])))
        if v != 1:
            chain.append(points[v][None])
    logger.debug("route through %d narrow passages",
                 sum(across.get(u) == v for u, v in itertools.pairwise(route)))
    return np.concatenate(chain, axis=0)


def _n_cells(scenario: Scenario, pitch: float) -> int:
    # Counted, not built: a huge airspace would not fit its axis arrays in memory.
    return math.prod(_axis_count(hi - lo, pitch) + 2 for lo, hi in scenario.bounds_array)


def _axis_count(length: float, pitch: float) -> int:
    """Cells along an axis of ``length`` m at ``pitch`` (at least one)."""
    return max(1, int(math.floor(length / pitch + 1e-9)))


def _resolutions(config: PlannerConfig, scenario: Scenario) -> list[float]:
    """Pitches to try: ``resolution_m``, doubled until the grid fits ``max_cells`` (a large
    airspace), then halved down to ``min_resolution_m`` while the grid still fits."""
    first = config.resolution_m
    extent = float(np.ptp(scenario.bounds_array, axis=1).max())
    while _n_cells(scenario, first) > config.max_cells and first < extent:
        first *= 2.0
    if first > config.resolution_m:
        logger.warning("%s: the airspace needs more than max_cells=%d cells at %g m; "
                       "planning from %g m", scenario.name, config.max_cells,
                       config.resolution_m, first)
    out = [first]
    while (out[-1] / 2.0 >= config.min_resolution_m - 1e-9
           and _n_cells(scenario, out[-1] / 2.0) <= config.max_cells):
        out.append(out[-1] / 2.0)
    return out


def _plan_at(
    scenario: Scenario,
    config: PlannerConfig,
    grid: _Grid,
    start: np.ndarray,
    goal: np.ndarray,
    c_start: float,
    c_goal: float,
    escape_to: float | None = None,
    passages: bool = False,
) -> np.ndarray | None:
    """One attempt on ``grid``: the vertices between start and goal ``(m, 3)`` (the thinned
    grid path, with any steps out to clearance ``escape_to`` (:func:`_escape`) at its ends),
    or ``None``. With ``passages``, the grid's components may be joined by straight segments
    through gaps too narrow for it (:func:`_route_via_passages`)."""
    pitch, min_len = grid.pitch, config.edge_check_m
    radius = config.connect_radius_cells
    ends = []
    for label, point, clearance in (("start", start, c_start), ("goal", goal, c_goal)):
        links = _endpoint_links(scenario, grid, point, clearance, radius, min_len)
        hop = None
        if not links and escape_to is not None:
            # On (or just outside) the buffer no certified segment may leave the point:
            # step straight out from the obstacle first.
            hop = _escape(scenario, point, clearance, escape_to)
            if hop is not None:
                links = _endpoint_links(scenario, grid, hop,
                                        float(scenario.signed_distance(hop)), radius, min_len)
        if not links:
            logger.debug("resolution %g m: %s not linked to any free cell", pitch, label)
            return None
        ends.append((hop, links))
    (start_hop, start_links), (goal_hop, goal_links) = ends
    a = start if start_hop is None else start_hop
    b = goal if goal_hop is None else goal_hop
    if passages:
        route = _route_via_passages(scenario, config, grid, a, start_links, b, goal_links)
        if route is None:
            return None
        chain = [route]
    else:
        if not _connected(grid, start_links, goal_links):
            logger.debug("resolution %g m: start and goal in different free components", pitch)
            return None
        # Connected: A* finds a path (the components are its graph's).
        chain = [_thin(grid, _astar(grid, b, start_links, goal_links))]
    if start_hop is not None:
        chain.insert(0, start_hop[None])
    if goal_hop is not None:
        chain.append(goal_hop[None])
    return np.concatenate(chain, axis=0)


#: Start, goal (m) and their clearances (m), checked by :func:`_endpoints`.
Endpoints = tuple[np.ndarray, np.ndarray, float, float]


def _endpoints(scenario: Scenario) -> Endpoints:
    """Start, goal and their clearances; :class:`PlanningError` for a start or goal outside
    the bounds or the buffer."""
    start = np.asarray(scenario.start, dtype=float)
    goal = np.asarray(scenario.goal, dtype=float)
    return start, goal, _check_endpoint(scenario, "start", start), _check_endpoint(
        scenario, "goal", goal)


def _line_of_sight(
    scenario: Scenario, config: PlannerConfig, ends: Endpoints
) -> np.ndarray | None:
    """The straight track when start and goal see each other with the margin, else None."""
    start, goal, c_start, c_goal = ends
    clear = _segments_safe(scenario.field, start[None], goal[None], np.array([c_start]),
                           np.array([c_goal]), scenario.buffer + config.margin_m,
                           config.edge_check_m)
    if not clear[0]:
        return None
    result = densify(np.stack([start, goal]), config.max_spacing_m)
    result[0], result[-1] = start, goal
    logger.info("%s: start and goal in line of sight, %d waypoints", scenario.name, len(result))
    return result


def _plan_uncached(scenario: Scenario, config: PlannerConfig, ends: Endpoints) -> np.ndarray:
    t0 = time.perf_counter()
    start, goal, c_start, c_goal = ends
    # Escape steps only where the grid alone finds nothing, so that every track planned
    # without them stays as it was (the cache key does not change); from a point on the
    # buffer no certified segment leaves, so that pass alone.
    escape_to = scenario.buffer + config.margin_m + config.edge_check_m
    tightest = min(c_start, c_goal)
    modes = [None] if tightest >= scenario.buffer + _EPS else []
    if tightest < escape_to:
        modes.append(escape_to)
    pitches = _resolutions(config, scenario)
    passes = [(mode, pitch, False) for mode in modes for pitch in pitches]
    # Last, gaps too narrow for the grid, each crossed by one straight segment: again only
    # where nothing else was found, so no earlier plan changes.
    passes += [(mode, pitch, True) for mode in modes for pitch in pitches]
    # Each pitch's grid is built once (the passes after the first reuse it; at most ~300 MB
    # for max_cells, all pitches together).
    grids: dict[float, _Grid] = {}
    tried = []
    for mode, pitch, passages in passes:
        n_cells = _n_cells(scenario, pitch)
        if n_cells > config.max_cells:
            logger.info("skipping resolution %g m: %d cells > max_cells", pitch, n_cells)
            continue
        if pitch not in tried:
            tried.append(pitch)
        if pitch not in grids:
            grids[pitch] = _build_grid(scenario, pitch, scenario.buffer + config.margin_m,
                                       config.edge_check_m)
        cells = _plan_at(scenario, config, grids[pitch], start, goal, c_start, c_goal, mode,
                         passages)
        how = " through narrow passages" if passages else ""
        if cells is None:
            logger.info("%s: no path at resolution %g m%s", scenario.name, pitch, how)
            continue
        chain = np.concatenate([start[None], cells, goal[None]], axis=0)
        step = np.sqrt((np.diff(chain, axis=0) ** 2).sum(axis=-1))
        chain = chain[np.concatenate([[True], step > 0])]
        if len(chain) == 1:  # start == goal
            chain = np.stack([start, goal])
        result = densify(chain, config.max_spacing_m)
        result[0], result[-1] = start, goal
        logger.info(
            "%s: planned %d waypoints at resolution %g m%s in %.3f s",
            scenario.name,
            len(result),
            pitch,
            how,
            time.perf_counter() - t0,
        )
        return result
    if not tried:
        raise PlanningError(f"{scenario.name}: no grid fits max_cells={config.max_cells}")
    gap = 2.0 * (scenario.buffer + config.margin_m) + tried[-1]
    raise PlanningError(
        f"{scenario.name}: no collision-free path from start to goal at resolution "
        f"{tried[0]:g} m "
        f"(retried down to {tried[-1]:g} m, and through narrow gaps): "
        f"start or goal enclosed, or every way out narrower than about "
        f"2 x (buffer + margin) + pitch = {gap:g} m along more than a straight slot (give the "
        "raw track as waypoints, or plan with a finer PlannerConfig.min_resolution_m)"
    )


def main() -> None:
    """``python -m uav_spline_env.planner --package``: rebuild :data:`PACKAGED_PLANS`."""
    import argparse

    from uav_spline_env.scenarios import TEST_SEEDS, TRAIN_SEEDS, default_suite, paper_like

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--package", action="store_true", required=True)
    ap.add_argument("--train", type=int, default=4096, help="first N train-split seeds")
    ap.add_argument("--test", type=int, default=64, help="first N test-split seeds")
    args = ap.parse_args()
    seeds = list(TRAIN_SEEDS[: args.train]) + list(TEST_SEEDS[: args.test])
    n = write_packaged_plans(default_suite() + [paper_like(s) for s in seeds])
    print(f"{n} plans -> {PACKAGED_PLANS}")


if __name__ == "__main__":
    main()

"""Time the Baseline Polyline planner on paper-like scenarios (one core, cache off), as a ratio
against a straightforward implementation of the same search.

Usage::

    python benchmarks/planner_time.py [--seeds 1 2 3 4 5] [--repeat 3] [--ref-repeat 2]
                                      [--resolution 20]

On :func:`uav_spline_env.scenarios.paper_like` scenarios. Prints
the best-of-``repeat`` wall time per plan and the number of waypoints (absolute, for scale).

The reference (:func:`reference_plan`) is a textbook plain-Python A* (heapq, dicts, tuples)
over the planner's graph: the same cell centres, free test, 26-connectivity, Euclidean edge
cost, start / goal links and per-obstacle edge-safety test, but nothing precomputed or
vectorised: each cell's exact distances are computed in Python floats when the search first
looks at it, each edge is tested when the search relaxes it. Both run on each scenario,
interleaved (best of ``repeat`` / ``ref-repeat``); the script prints the reference time, the
ratio reference / planner and the median ratio, and checks that both find a path of the same
length (the planner's thinning and splitting of segments keep the length). It exits non-zero
if a length differs. ``--ref-repeat 0`` skips the reference.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import heapq  # noqa: E402
import itertools  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402

from uav_spline_env.planner import PlannerConfig, plan_path  # noqa: E402
from uav_spline_env.scenarios import paper_like  # noqa: E402
from uav_spline_env.world import Cylinder, Obstacle, Scenario  # noqa: E402

# --------------------------------------------------------------------------------------------
# Straightforward reference: the same grid search written plainly
# --------------------------------------------------------------------------------------------

#: The 26 neighbour steps of the grid.
STEPS = tuple(s for s in itertools.product((-1, 0, 1), repeat=3) if s != (0, 0, 0))
#: The virtual goal node of the reference search (not a cell).
GOAL_NODE = (-1, -1, -1)


def obstacle_distance(o: Obstacle) -> Callable[[float, float, float], float]:
    """Exact signed distance to one obstacle at a point, in plain Python floats (the formulas
    of :mod:`uav_spline_env.world`, written with the same operations as its numpy version)."""
    if isinstance(o, Cylinder):
        cx, cy = (float(v) for v in o.center)
        r = float(o.radius)
        zc, hz = 0.5 * (o.z[0] + o.z[1]), 0.5 * (o.z[1] - o.z[0])

        def cylinder(x: float, y: float, z: float) -> float:
            dx, dy = x - cx, y - cy
            dr = math.sqrt(dx * dx + dy * dy) - r
            dz = abs(z - zc) - hz
            a, b = max(dr, 0.0), max(dz, 0.0)
            return math.sqrt(a * a + b * b) + min(max(dr, dz), 0.0)

        return cylinder
    c = [0.5 * (lo + hi) for lo, hi in zip(o.min, o.max, strict=True)]
    h = [0.5 * (hi - lo) for lo, hi in zip(o.min, o.max, strict=True)]

    def box(x: float, y: float, z: float) -> float:
        qx, qy, qz = abs(x - c[0]) - h[0], abs(y - c[1]) - h[1], abs(z - c[2]) - h[2]
        ex, ey, ez = max(qx, 0.0), max(qy, 0.0), max(qz, 0.0)
        return math.sqrt(ex * ex + ey * ey + ez * ez) + min(max(qx, qy, qz), 0.0)

    return box


def bisection_safe(f, a, b, fa: float, fb: float, need: float, min_len: float) -> bool:
    """Does the segment ``a -> b`` keep ``f >= need``? ``f`` is 1-Lipschitz, so a piece with
    ``f(a) + f(b) - length >= 2 * need`` is safe; otherwise it is halved, down to ``min_len``
    (an undecided piece shorter than that is unsafe, as in the planner)."""
    if fa < need or fb < need:
        return False
    pieces = [(a, b, fa, fb)]
    while pieces:
        a, b, fa, fb = pieces.pop()
        length = math.sqrt(sum((q - p) * (q - p) for p, q in zip(a, b, strict=True)))
        if not fa + fb - length < 2.0 * need:
            continue
        if length < min_len:
            return False
        m = tuple(0.5 * (p + q) for p, q in zip(a, b, strict=True))
        fm = f(*m)
        if fm < need:
            return False
        pieces += [(a, m, fa, fm), (m, b, fm, fb)]
    return True


def secant_bound(f0: float, f1: float, fm: float, f2: float) -> float:
    """Lower bound of a convex ``f`` on the edge ``u -> u + d`` from its values at ``u - d, u,
    u + d, u + 2d``: the larger of the two secant lines extended over the edge, and their
    crossing. The planner certifies an edge with it before bisecting (it accepts some edges
    that keep ``buffer`` but less than ``buffer + edge_check_m / 2``, so it is part of the test,
    not only a speed-up)."""
    slope_l, slope_r = f0 - fm, f2 - f1
    bound = min(max(f0, f1 - slope_r), max(f0 + slope_l, f1))
    denom, num = slope_r - slope_l, f0 - f1 + slope_r
    if denom > 0 and 0 < num < denom:
        bound = min(bound, f0 + slope_l * (num / denom))
    return bound


def reference_search(scenario: Scenario, config: PlannerConfig, pitch: float) -> float | None:
    """Shortest start-goal path length on the planner's grid graph at ``pitch``, or ``None``.

    A textbook A* (heapq, dicts, tuples) over the same graph as :mod:`uav_spline_env.planner`:
    the same cell centres, a cell free when its exact clearance is ``>= buffer + margin_m``,
    26-connected, edge cost the Euclidean length, the exact start and goal linked to free cells
    within ``connect_radius_cells`` pitches, and the same safety test of an edge, obstacle by
    obstacle. Nothing is precomputed or vectorised: a cell's distances are computed (and
    memoised) when the search first looks at it, an edge is tested when the search relaxes it.
    """
    obstacles = [obstacle_distance(o) for o in scenario.obstacles]
    need = scenario.buffer + 1e-9  # the planner's clearance slack
    threshold = scenario.buffer + config.margin_m
    cap = threshold + 3.0 * pitch  # the planner stores clearances capped at this (links only)
    min_len = config.edge_check_m
    centres = []
    for lo, hi in scenario.bounds:
        n = max(1, int(math.floor((hi - lo) / pitch + 1e-9)))
        offset = 0.5 * ((hi - lo) - (n - 1) * pitch)
        centres.append([lo + offset + pitch * i for i in range(n)])
    shape = tuple(len(axis) for axis in centres)

    def point(cell: tuple[int, int, int]) -> tuple[float, float, float]:
        return (centres[0][cell[0]], centres[1][cell[1]], centres[2][cell[2]])

    def inside(cell: tuple[int, int, int]) -> bool:
        return all(0 <= c < size for c, size in zip(cell, shape, strict=True))

    memo: dict[tuple[int, int, int], list[float]] = {}

    def distances(cell: tuple[int, int, int]) -> list[float]:
        if cell not in memo:
            memo[cell] = [f(*point(cell)) for f in obstacles]
        return memo[cell]

    def clearance(cell: tuple[int, int, int]) -> float:
        return min(distances(cell), default=math.inf)

    def is_free(cell: tuple[int, int, int]) -> bool:
        return inside(cell) and clearance(cell) >= threshold

    def edge_safe(u: tuple[int, int, int], d: tuple[int, int, int]) -> bool:
        """The edge between free cells ``u`` and ``u + d``, against each obstacle in turn: the
        Lipschitz bound, else the secant bound (when ``u - d`` and ``u + 2d`` are cells), else
        bisection. (The planner tests an edge only against obstacles whose neighbourhood block
        holds both ends; edges outside a block always pass the Lipschitz bound, so no block
        test is needed here.)"""
        if next(c for c in d if c) < 0:  # orient it as the planner does (first step > 0)
            u, d = tuple(a + b for a, b in zip(u, d, strict=True)), tuple(-c for c in d)
        v = tuple(a + b for a, b in zip(u, d, strict=True))
        before = tuple(a - b for a, b in zip(u, d, strict=True))
        after = tuple(a + b for a, b in zip(v, d, strict=True))
        has_line = inside(before) and inside(after)
        length = pitch * math.sqrt(sum(c * c for c in d))
        if 0.5 * (clearance(u) + clearance(v) - length) >= need:
            return True  # the Lipschitz bound below for all obstacles at once (f >= clearance)
        for n, f in enumerate(obstacles):
            f0, f1 = distances(u)[n], distances(v)[n]
            if 0.5 * (f0 + f1 - length) >= need:  # Lipschitz bound
                continue
            if has_line and secant_bound(f0, f1, distances(before)[n], distances(after)[n]) >= need:
                continue
            if not bisection_safe(f, point(u), point(v), f0, f1, need, min_len):
                return False
        return True

    def min_field(x: float, y: float, z: float) -> float:
        return min((f(x, y, z) for f in obstacles), default=math.inf)

    def links(p: tuple[float, float, float]) -> dict[tuple[int, int, int], float]:
        """Free cells within ``connect_radius_cells`` pitches of ``p`` linked by a safe segment
        (checked against the nearest-obstacle field, as the planner does)."""
        radius = config.connect_radius_cells * pitch
        near = [
            [i for i, c in enumerate(axis) if abs(c - x) <= radius + pitch]
            for axis, x in zip(centres, p, strict=True)
        ]
        out = {}
        c_p = min_field(*p)
        for cell in itertools.product(*near):
            if not is_free(cell):
                continue
            q = point(cell)
            dist = math.sqrt(sum((b - a) * (b - a) for a, b in zip(p, q, strict=True)))
            c_q = min(cap, clearance(cell))
            if dist <= radius + 1e-9 and bisection_safe(min_field, p, q, c_p, c_q, need, min_len):
                out[cell] = dist
        return out

    goal = tuple(float(v) for v in scenario.goal)
    start_links, goal_links = links(tuple(float(v) for v in scenario.start)), links(goal)

    def h(cell: tuple[int, int, int]) -> float:
        return math.dist(point(cell), goal)

    # A* from a virtual start node (linked to start_links) to a virtual goal node GOAL_NODE.
    g = dict(start_links)
    heap = [(cost + h(cell), cell) for cell, cost in start_links.items()]
    heapq.heapify(heap)
    done = set()
    while heap:
        f_u, u = heapq.heappop(heap)
        if u == GOAL_NODE:
            return f_u
        if u in done:
            continue
        done.add(u)
        if u in goal_links and g[u] + goal_links[u] < g.get(GOAL_NODE, math.inf):
            g[GOAL_NODE] = g[u] + goal_links[u]
            heapq.heappush(heap, (g[GOAL_NODE], GOAL_NODE))
        for d in STEPS:
            v = (u[0] + d[0], u[1] + d[1], u[2] + d[2])
            if v in done or not is_free(v):
                continue
            g_v = g[u] + pitch * math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            if g_v < g.get(v, math.inf) and edge_safe(u, d):
                g[v] = g_v
                heapq.heappush(heap, (g_v + h(v), v))
    return None


def reference_plan(scenario: Scenario, config: PlannerConfig) -> tuple[float, float]:
    """``(pitch, path length)``: :func:`reference_search` at ``resolution_m``, halved down to
    ``min_resolution_m`` while there is no path (the planner's retry)."""
    pitch = config.resolution_m
    while pitch >= config.min_resolution_m - 1e-9:
        cost = reference_search(scenario, config, pitch)
        if cost is not None:
            return pitch, cost
        pitch /= 2.0
    raise RuntimeError(f"{scenario.name}: the reference found no path")


def path_length(path: np.ndarray) -> float:
    """Length of a polyline ``(W, 3)``, m."""
    return float(np.sqrt((np.diff(path, axis=0) ** 2).sum(axis=-1)).sum())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    parser.add_argument("--repeat", type=int, default=3, help="planner runs per scenario")
    parser.add_argument(
        "--ref-repeat", type=int, default=2, help="reference runs per scenario (0: skip it)"
    )
    parser.add_argument("--resolution", type=float, default=PlannerConfig().resolution_m)
    args = parser.parse_args()
    config = PlannerConfig(resolution_m=args.resolution, use_cache=False)
    times, ratios, mismatches = [], [], 0
    for seed in args.seeds:
        scenario = paper_like(seed)
        best, best_ref = np.inf, np.inf
        for r in range(max(args.repeat, args.ref_repeat)):  # interleaved, best of each
            if r < args.repeat:
                t0 = time.perf_counter()
                path = plan_path(scenario, config)
                best = min(best, time.perf_counter() - t0)
            if r < args.ref_repeat:
                t0 = time.perf_counter()
                ref_pitch, ref_cost = reference_plan(scenario, config)
                best_ref = min(best_ref, time.perf_counter() - t0)
        times.append(best)
        line = (
            f"{scenario.name:24s} obstacles={len(scenario.obstacles):3d} "
            f"waypoints={len(path):3d} time={best:.3f} s"
        )
        if args.ref_repeat > 0:
            # The planner's output is the search path with collinear vertices dropped and long
            # segments split: the same length, so it is compared with the reference's cost.
            length = path_length(path)
            same = math.isclose(length, ref_cost, rel_tol=1e-9, abs_tol=1e-6)
            mismatches += not same
            ratios.append(best_ref / best)
            line += (
                f" | reference {best_ref:7.3f} s at {ref_pitch:g} m, ratio {best_ref / best:6.1f}x,"
                f" length {length:.3f} vs {ref_cost:.3f} m {'same' if same else 'DIFFERENT'}"
            )
        print(line, flush=True)
    print(f"mean {np.mean(times):.3f} s, max {np.max(times):.3f} s per plan")
    if ratios:
        print(
            f"speed-up over the plain-Python reference: median {np.median(ratios):.1f}x "
            f"(min {np.min(ratios):.1f}x, max {np.max(ratios):.1f}x) over {len(ratios)} "
            f"scenarios; path lengths {'all equal' if not mismatches else f'{mismatches} DIFFER'}"
        )
    if mismatches:
        raise SystemExit(f"{mismatches} scenario(s): the reference path length differs")


if __name__ == "__main__":
    main()

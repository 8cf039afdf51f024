"""Tests of the Baseline Polyline planner (uav_spline_env.planner)."""

from __future__ import annotations

import itertools
import logging
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from uav_spline_env import planner
from uav_spline_env.planner import PlannerConfig, PlanningError, plan_path, raw_waypoints
from uav_spline_env.world import Box, Cylinder, Obstacle, ObstacleField, Scenario

BOUNDS = ((0.0, 2000.0), (0.0, 2000.0), (0.0, 500.0))
START = (0.0, 0.0, 20.0)
GOAL = (2000.0, 1800.0, 200.0)
NO_CACHE = PlannerConfig(use_cache=False)


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path, monkeypatch):
    """Point the disk cache at a fresh temporary directory and empty the memory cache."""
    monkeypatch.setenv(planner.CACHE_ENV_VAR, str(tmp_path / "plans"))
    planner.clear_memory_cache()
    yield
    planner.clear_memory_cache()


def make(obstacles, name="t", **kw) -> Scenario:
    args = dict(name=name, bounds=BOUNDS, start=START, goal=GOAL, buffer=5.0)
    args.update(kw)
    return Scenario(obstacles=tuple(obstacles), **args)


def dense_points(path: np.ndarray, spacing: float = 0.25) -> np.ndarray:
    """Points along every segment of ``path`` at most ``spacing`` m apart, ends included."""
    out = []
    for a, b in itertools.pairwise(path):
        n = int(np.ceil(np.linalg.norm(b - a) / spacing)) + 1
        out.append(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))
    return np.concatenate(out)


def assert_valid(scenario: Scenario, path: np.ndarray, max_spacing: float = 100.0) -> None:
    assert path.ndim == 2 and path.shape[1] == 3 and path.shape[0] >= 2
    assert path.dtype == np.float64
    assert np.array_equal(path[0], np.asarray(scenario.start, dtype=float))
    assert np.array_equal(path[-1], np.asarray(scenario.goal, dtype=float))
    pts = dense_points(path)
    assert scenario.signed_distance(pts).min() >= scenario.buffer
    assert scenario.bounds_distance(pts).min() >= 0.0
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    assert seg.min() > 0.0
    assert seg.max() <= max_spacing + 1e-9


def random_scenario(seed: int) -> Scenario:
    """10-40 cylinders/boxes biased toward the start-goal line, some thin; start/goal clear."""
    rng = np.random.default_rng(seed)
    start, goal = np.asarray(START), np.asarray(GOAL)
    direction = (goal - start)[:2] / np.linalg.norm((goal - start)[:2])
    normal = np.array([-direction[1], direction[0]])
    obstacles: list[Obstacle] = []
    n_target = int(rng.integers(10, 41))
    while len(obstacles) < n_target:
        if rng.random() < 0.7:
            t = rng.uniform(0.05, 0.95)
            xy = start[:2] + t * (goal - start)[:2] + rng.uniform(-200, 200) * normal
        else:
            xy = rng.uniform(0, 2000, size=2)
        top = float(rng.uniform(30, 450))
        if rng.random() < 0.5:
            radius = float(rng.uniform(1, 8) if rng.random() < 0.3 else rng.uniform(10, 80))
            o: Obstacle = Cylinder(center=(float(xy[0]), float(xy[1])), radius=radius, z=(0.0, top))
        else:
            half = rng.uniform(5, 120, size=2)
            z0 = 0.0 if rng.random() < 0.8 else float(rng.uniform(0, top - 10))
            o = Box(
                min=(float(xy[0] - half[0]), float(xy[1] - half[1]), z0),
                max=(float(xy[0] + half[0]), float(xy[1] + half[1]), top),
            )
        if make([o]).signed_distance(np.array([START, GOAL])).min() > 8.0:
            obstacles.append(o)
    return make(obstacles, name=f"random-{seed}")


def wall_with_gap(gap_x0: float, gap_width: float, y0: float = 900.0, thickness: float = 20.0):
    """A wall across the whole airspace (x and z) at ``y0``, with a full-height slot."""
    return [
        Box(min=(0.0, y0, 0.0), max=(gap_x0, y0 + thickness, 500.0)),
        Box(min=(gap_x0 + gap_width, y0, 0.0), max=(2000.0, y0 + thickness, 500.0)),
    ]


def crossings(path: np.ndarray, y: float) -> np.ndarray:
    """x of each point where the polyline crosses the plane ``y``."""
    xs = []
    for a, b in itertools.pairwise(path):
        if (a[1] - y) * (b[1] - y) <= 0 and a[1] != b[1]:
            t = (y - a[1]) / (b[1] - a[1])
            xs.append(a[0] + t * (b[0] - a[0]))
    return np.asarray(xs)


# ------------------------------------------------------------------------------------------


def test_empty_airspace_endpoints_and_density():
    s = make([])
    path = plan_path(s, NO_CACHE)
    assert_valid(s, path)
    assert 20 <= len(path) <= 60


def _tower_beside_the_line(clearance: float) -> Cylinder:
    """A 5 m tower whose surface is ``clearance`` m from the START-GOAL line, mid-way."""
    off = clearance + 5.0
    h = np.hypot(GOAL[0] - START[0], GOAL[1] - START[1])
    centre = (1000.0 - off * 1800.0 / h, 900.0 + off * 2000.0 / h)
    return Cylinder(center=centre, radius=5.0, z=(0.0, 500.0))


@pytest.mark.parametrize("goal", [GOAL, (0.0, 0.0, 40.0), (0.0, 0.0, 20.001)])
def test_start_and_goal_in_line_of_sight_give_the_straight_track(goal):
    # A tower 10 m beside the line: clear of buffer + margin, so no grid search (a 20 m grid
    # made a 37 m zig-zag of a clear 20 m hop).
    s = make([_tower_beside_the_line(10.0)] if goal == GOAL else [], goal=goal)
    path = plan_path(s)
    assert_valid(s, path)
    d = np.asarray(goal) - np.asarray(START)
    assert np.linalg.norm(np.diff(path, axis=0), axis=1).sum() == pytest.approx(np.linalg.norm(d))
    assert np.abs(np.cross(path - np.asarray(START), d)).max() < 1e-9 * np.linalg.norm(d) ** 2


def test_a_line_of_sight_grazing_the_margin_is_searched():
    # The tower 5.3 m off the line: outside the buffer, inside buffer + margin (5.5 m).
    s = make([_tower_beside_the_line(5.3)])
    path = plan_path(s, NO_CACHE)
    assert_valid(s, path)
    assert np.abs(np.cross(path - np.asarray(START), np.subtract(GOAL, START))).max() > 1.0


def test_paper_like_obstacles():
    s = make(
        [
            Cylinder(center=(500.0, 500.0), radius=40.0, z=(0.0, 300.0)),
            Box(min=(900.0, 700.0, 0.0), max=(1100.0, 1000.0, 350.0)),
            Cylinder(center=(1500.0, 1350.0), radius=60.0, z=(0.0, 450.0)),
        ]
    )
    path = plan_path(s, NO_CACHE)
    assert_valid(s, path)
    assert 20 <= len(path) <= 60


@settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(seed=st.integers(min_value=0, max_value=10_000))
def test_random_scenarios_keep_buffer(seed):
    s = random_scenario(seed)
    path = plan_path(s, NO_CACHE)
    assert_valid(s, path)


@pytest.mark.parametrize(("gap_x0", "gap_width"), [(1000.0, 40.0), (1013.7, 40.0), (600.0, 35.0)])
def test_wall_gap_is_used(gap_x0, gap_width):
    s = make(wall_with_gap(gap_x0, gap_width))
    path = plan_path(s, NO_CACHE)
    assert_valid(s, path)
    xs = crossings(path, 910.0)
    assert len(xs) >= 1
    assert np.all((xs > gap_x0 + 5.0) & (xs < gap_x0 + gap_width - 5.0))


def test_narrow_gap_needs_finer_grid(caplog):
    # Free centres in the 30 m slot must lie in [1010.5, 1029.5]: none at pitch 20 (centres
    # 10, 30, ...), so the planner has to retry at 10 m.
    s = make(wall_with_gap(1005.0, 30.0))
    with caplog.at_level(logging.INFO, logger=planner.__name__):
        path = plan_path(s, NO_CACHE)
    assert_valid(s, path)
    assert "no path at resolution 20 m" in caplog.text
    xs = crossings(path, 910.0)
    assert np.all((xs > 1010.0) & (xs < 1030.0))


def test_forest_of_thin_cylinders():
    rng = np.random.default_rng(3)
    obstacles = [
        Cylinder(center=(x + rng.uniform(-3, 3), y + rng.uniform(-3, 3)), radius=2.0, z=(0, 500))
        for x in np.arange(400.0, 1600.0, 30.0)
        for y in np.arange(400.0, 1600.0, 30.0)
    ]
    s = make(obstacles)
    assert_valid(s, plan_path(s, NO_CACHE))


def test_dense_boxes_with_narrow_streets():
    # 60 m blocks, 30 m streets, full height: the path must run along the streets.
    obstacles = [
        Box(min=(x, y, 0.0), max=(x + 60.0, y + 60.0, 500.0))
        for x in np.arange(300.0, 1500.0, 90.0)
        for y in np.arange(300.0, 1500.0, 90.0)
    ]
    s = make(obstacles)
    assert_valid(s, plan_path(s, NO_CACHE))


def slot_between(a: Obstacle, b: Obstacle, name: str = "slot") -> Scenario:
    return make([a, b], name=name)


NARROW = {
    # A 12 m slot in a wall: free centres need 5.5 m from both sides, so a band 1 m wide
    # (x in [1005.5, 1006.5]) that no grid of pitch 5 m or more hits.
    "vertical slot": wall_with_gap(1000.0, 12.0),
    "off-grid slot": wall_with_gap(1013.7, 13.7),
    "horizontal slot": [Box(min=(0.0, 900.0, 0.0), max=(2000.0, 920.0, 238.3)),
                        Box(min=(0.0, 900.0, 250.3), max=(2000.0, 920.0, 500.0))],
    # A 66 m gap in a wall closed by two towers but for 12 m between them.
    "between towers": wall_with_gap(980.0, 70.0) + [
        Cylinder(center=(990.0, 910.0), radius=20.0, z=(0.0, 500.0)),
        Cylinder(center=(1042.0, 910.0), radius=20.0, z=(0.0, 500.0))],
    "two walls": wall_with_gap(500.0, 12.0) + wall_with_gap(1500.0, 12.0, y0=1300.0),
    # The slot's middle plugged by a block, a door under a lintel: crossed off the middle.
    "plugged slot": wall_with_gap(1000.0, 12.0) + [Box(min=(990.0, 890.0, 200.0),
                                                       max=(1022.0, 930.0, 300.0))],
    "door": wall_with_gap(1000.0, 12.0) + [Box(min=(990.0, 890.0, 60.0),
                                               max=(1022.0, 930.0, 500.0))],
    # A 7 m gap between a wall and the floor: the track runs along the floor.
    "under a wall": [Box(min=(0.0, 900.0, 7.0), max=(2000.0, 920.0, 500.0))],
    "beside a wall": [Box(min=(0.0, 900.0, 0.0), max=(1993.0, 920.0, 500.0))],
}


@pytest.mark.parametrize("name", NARROW)
def test_a_gap_narrower_than_the_grid_is_crossed_by_one_segment(name, caplog, monkeypatch):
    s = make(NARROW[name], name=name)
    with caplog.at_level(logging.INFO, logger=planner.__name__):
        path = plan_path(s, NO_CACHE)
    assert_valid(s, path)
    assert "through narrow passages" in caplog.text
    # Without the passages there is no path at all.
    monkeypatch.setattr(planner, "_route_via_passages", lambda *args: None)
    with pytest.raises(PlanningError, match="no collision-free path"):
        plan_path(s, NO_CACHE)


def test_a_slot_in_a_thin_wall_is_crossed_on_a_coarse_grid():
    # At 20 m, free cells on the two faces of a 1 m wall touch diagonally, though no safe edge
    # crosses it: the two sides are still two components, joined only by the slot.
    s = make(wall_with_gap(1000.0, 12.0, thickness=1.0))
    path = plan_path(s, PlannerConfig(use_cache=False, min_resolution_m=20.0))
    assert_valid(s, path)
    np.testing.assert_allclose(crossings(path, 900.5), 1006.0, atol=1e-9)


def test_a_gap_under_a_wall_is_crossed_midway_between_floor_and_buffer():
    # 7 m under the wall, buffer 5: the band that keeps the buffer is z in [0, 2]; the
    # crossing runs at 1 m, off the floor (a smoother gets room on both sides).
    s = make([Box(min=(0.0, 900.0, 7.0), max=(2000.0, 920.0, 500.0))])
    path = plan_path(s, NO_CACHE)
    assert_valid(s, path)
    heights = [a[2] + (910.0 - a[1]) / (b[1] - a[1]) * (b[2] - a[2])
               for a, b in itertools.pairwise(path) if (a[1] - 910.0) * (b[1] - 910.0) < 0]
    assert len(heights) == 1
    assert heights[0] == pytest.approx(1.0, abs=1e-9)


def test_the_passage_runs_through_the_middle_of_the_slot():
    s = make(wall_with_gap(1000.0, 12.0))
    xs = crossings(plan_path(s, NO_CACHE), 910.0)
    assert len(xs) >= 1
    np.testing.assert_allclose(xs, 1006.0, atol=1e-9)


def test_a_gap_narrower_than_twice_the_buffer_is_not_crossed():
    s = make(wall_with_gap(1000.0, 9.9))
    with pytest.raises(PlanningError, match="no collision-free path"):
        plan_path(s, NO_CACHE)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_plans_the_grid_finds_never_look_for_passages(seed, monkeypatch):
    def refuse(*args):
        raise AssertionError("searched for narrow passages")

    monkeypatch.setattr(planner, "_route_via_passages", refuse)
    s = random_scenario(seed)
    assert_valid(s, plan_path(s, NO_CACHE))


@pytest.mark.parametrize("seed", range(16))
def test_random_narrow_slots_are_crossed(seed):
    # Small airspaces, any buffer, a slot (vertical, or horizontal) from just over twice the
    # buffer to about as wide as the finest grid resolves, in a wall across the airspace.
    rng = np.random.default_rng(seed)
    side, height = 300.0, float(rng.choice([60.0, 200.0]))
    buffer = float(rng.uniform(0.0, 8.0))
    width = float(rng.uniform(2.0 * buffer + 0.6, 2.0 * buffer + 6.0))
    y0, thick = float(rng.uniform(90.0, 180.0)), float(rng.uniform(1.0, 40.0))
    if seed % 2:
        at = float(rng.uniform(0.2, 0.8)) * side
        wall = [Box(min=(0.0, y0, 0.0), max=(at, y0 + thick, height)),
                Box(min=(at + width, y0, 0.0), max=(side, y0 + thick, height))]
    else:
        at = float(rng.uniform(buffer + 1.0, height - width - buffer - 1.0))
        wall = [Box(min=(0.0, y0, 0.0), max=(side, y0 + thick, at)),
                Box(min=(0.0, y0, at + width), max=(side, y0 + thick, height))]
    s = Scenario(name=f"slot-{seed}", bounds=((0.0, side), (0.0, side), (0.0, height)),
                 start=(1.0, 1.0, height / 2), goal=(side - 1.0, side - 1.0, height / 2),
                 buffer=buffer, obstacles=tuple(wall))
    assert_valid(s, plan_path(s, NO_CACHE))


def random_obstacle(rng: np.random.Generator) -> Obstacle:
    centre = rng.uniform(-50.0, 50.0, size=3)
    size = rng.uniform(0.5, 40.0, size=3)
    if rng.random() < 0.5:
        return Cylinder(center=(float(centre[0]), float(centre[1])), radius=float(size[0]),
                        z=(float(centre[2]), float(centre[2] + size[2])))
    return Box(min=tuple(centre.tolist()), max=tuple((centre + size).tolist()))


@pytest.mark.parametrize("seed", range(40))
def test_nearest_points_of_two_obstacles(seed):
    rng = np.random.default_rng(seed)
    a, b = random_obstacle(rng), random_obstacle(rng)
    field_a, field_b = ObstacleField([a]), ObstacleField([b])
    pa, pb = planner._nearest_points(a, b)
    assume_apart = field_b.signed_distance(pa[None])[0]
    if assume_apart <= 0:  # overlapping: nothing to check
        return
    np.testing.assert_allclose(field_a.signed_distance(pa[None]), 0.0, atol=1e-6)
    np.testing.assert_allclose(field_b.signed_distance(pb[None]), 0.0, atol=1e-6)
    # No point of a's surface is nearer to b (sampled densely on a's bounding box, projected).
    lo, hi = planner._obstacle_aabb(a)
    samples = lo + rng.random((20000, 3)) * (hi - lo)
    surface = np.array([planner._project(a, q + 1e3 * (q - 0.5 * (lo + hi))) for q in samples])
    gap = np.linalg.norm(pb - pa)
    assert field_b.signed_distance(surface).min() >= gap - 1e-6


def test_enclosed_start_raises():
    # Walls at x = 50..60 and y = 50..60 and a roof at z = 60..70 box in the corner start.
    s = make(
        [
            Box(min=(50.0, 0.0, 0.0), max=(60.0, 60.0, 500.0)),
            Box(min=(0.0, 50.0, 0.0), max=(60.0, 60.0, 500.0)),
            Box(min=(0.0, 0.0, 60.0), max=(60.0, 60.0, 70.0)),
        ]
    )
    with pytest.raises(PlanningError, match="no collision-free path from start to goal"):
        plan_path(s, NO_CACHE)


def test_start_inside_buffer_raises():
    s = make([Cylinder(center=(3.0, 0.0), radius=1.0, z=(0.0, 100.0))])
    with pytest.raises(PlanningError, match="start .* clearance"):
        plan_path(s, NO_CACHE)


ROOF = Box(min=(400.0, 400.0, 0.0), max=(600.0, 600.0, 300.0))
TOWER = Cylinder(center=(1500.0, 1500.0), radius=100.0, z=(0.0, 450.0))


@pytest.mark.parametrize(
    ("obstacles", "kw", "first_step"),
    [
        # A start on a rooftop pad exactly at the buffer, and a few millimetres above it.
        ([ROOF, TOWER], dict(start=(500.0, 500.0, 305.0)), (0.0, 0.0, 0.75)),
        ([ROOF, TOWER], dict(start=(500.0, 500.0, 305.001)), (0.0, 0.0, 0.749)),
        # No buffer, the start on a wall face: it touches the obstacle.
        ([ROOF], dict(start=(400.0, 500.0, 100.0), buffer=0.0), (-0.75, 0.0, 0.0)),
        # A goal on a tower's side at the buffer.
        ([TOWER], dict(goal=(1395.0, 1500.0, 200.0)), None),
    ],
)
def test_endpoints_on_the_buffer_step_straight_out(obstacles, kw, first_step):
    # From such a point no segment can be certified to keep the buffer, so every grid link
    # failed (the tie was refused, a start 1 mm outside it found "no path"); the planner
    # now steps out along the nearest obstacle's normal, which keeps the buffer by convexity.
    s = make(obstacles, **kw)
    path = plan_path(s, NO_CACHE)
    assert_valid(s, path)
    if first_step is not None:
        np.testing.assert_allclose(path[1] - path[0], first_step, atol=1e-9)
    else:
        end = path[-2] - path[-1]
        np.testing.assert_allclose(end / np.linalg.norm(end), (-1.0, 0.0, 0.0), atol=1e-9)
        assert s.signed_distance(path[-2]) == pytest.approx(s.buffer + 0.75)


def _on_the_buffer(rng: np.random.Generator, buffer: float) -> tuple[Obstacle, np.ndarray]:
    """A floor-standing box or cylinder and a point exactly ``buffer`` from it: off a face, an
    edge, a corner or a rim, at the floor's height or above."""
    z1 = float(rng.uniform(20.0, 200.0))
    if rng.random() < 0.5:
        lo, hi = np.array([400.0, 400.0, 0.0]), np.array([600.0, 600.0, z1])
        # Each axis below, inside or above the box; the point at ``buffer`` from the box.
        side = rng.integers(-1, 2, 3)
        side[2] = max(side[2], 0) if rng.random() < 0.5 else 0  # not below the floor
        if not side.any():
            side[0] = 1
        inside = rng.uniform(lo, hi)
        direction = np.where(side != 0, side * rng.uniform(0.1, 1.0, 3), 0.0)
        direction /= np.linalg.norm(direction)
        base = np.where(side < 0, lo, np.where(side > 0, hi, inside))
        point = base + buffer * direction
        if rng.random() < 0.3 and side[2] == 0:
            point[2] = 0.0  # on the airspace floor
        return Box(min=tuple(lo), max=tuple(hi)), point
    angle = rng.uniform(0.0, 2 * np.pi)
    radial = np.array([np.cos(angle), np.sin(angle), 0.0])
    over = rng.random() < 0.3
    z = z1 + buffer if over else (0.0 if rng.random() < 0.3 else rng.uniform(0.0, z1))
    r = rng.uniform(0.0, 100.0) if over else 100.0 + buffer
    return Cylinder(center=(500.0, 500.0), radius=100.0, z=(0.0, z1)), np.array(
        [500.0, 500.0, 0.0]) + r * radial + (0.0, 0.0, z)


@settings(max_examples=400, deadline=None)
@given(seed=st.integers(min_value=0, max_value=100_000))
def test_a_step_out_from_the_buffer_keeps_it(seed):
    # A point on the buffer of a floor-standing obstacle, with small obstacles scattered a
    # few metres around it: whenever the planner steps out, the step keeps the buffer, stays
    # in the airspace and ends at the target; alone beside the obstacle, it always steps out.
    rng = np.random.default_rng(seed)
    buffer = float(rng.choice([0.0, 5.0]))
    main, start = _on_the_buffer(rng, buffer)
    others = []
    for _ in range(int(rng.integers(0, 4))):
        c = start + rng.uniform(-8.0, 8.0, 3)
        h = rng.uniform(0.05, 1.0, 3)
        others.append(Box(min=tuple(map(float, c - h)), max=tuple(map(float, c + h))))
    s = make([main, *others], start=tuple(map(float, start)), buffer=buffer)
    clearance = float(s.signed_distance(start))
    assume(clearance >= buffer - 1e-9 and s.bounds_distance(start) >= 0)
    target = buffer + 0.75
    out = planner._escape(s, start, clearance, target)
    if not others:
        assert out is not None
    if out is not None:
        seg = start + np.linspace(0.0, 1.0, 2001)[:, None] * (out - start)
        assert s.signed_distance(seg).min() >= buffer - 1e-9
        assert s.bounds_distance(seg).min() >= 0.0
        assert s.signed_distance(out) >= target - 1e-9


def test_a_start_the_grid_can_link_is_planned_without_a_step():
    # 2 mm outside the buffer: no link at 20 m, one at 10 m. The track is the one the grid
    # gives (planned before escape steps existed), not a step out at 20 m.
    s = make([ROOF, TOWER], start=(505.0, 505.0, 305.002))
    path = plan_path(s, NO_CACHE)
    assert_valid(s, path)
    assert path[1][2] != pytest.approx(305.75)


def test_goal_outside_bounds_raises():
    s = make([], goal=(2100.0, 1800.0, 200.0))
    with pytest.raises(PlanningError, match="goal .* outside"):
        plan_path(s, NO_CACHE)


def test_deterministic():
    s = random_scenario(7)
    a = plan_path(s, NO_CACHE)
    b = plan_path(s, NO_CACHE)
    assert np.array_equal(a, b)


def test_jagged_not_shortcut():
    # Grid vertices (all rows but start and goal, before splitting) never continue straight.
    s = random_scenario(11)
    path = plan_path(s, PlannerConfig(use_cache=False, max_spacing_m=1e6))
    inner = path[1:-1]
    for a, b, c in zip(inner[:-2], inner[1:-1], inner[2:], strict=True):
        assert np.linalg.norm(np.cross(b - a, c - b)) > 1e-6
    # And the track is not the straight line: it has several direction changes.
    assert len(path) >= 4


def test_splits_long_segments():
    s = make([])
    for spacing in (50.0, 100.0, 300.0):
        path = plan_path(s, PlannerConfig(use_cache=False, max_spacing_m=spacing))
        assert_valid(s, path, max_spacing=spacing)


def test_memory_cache_hit_does_not_replan(monkeypatch):
    s = random_scenario(5)
    calls = []
    real = planner._astar

    def counting(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(planner, "_astar", counting)
    first = raw_waypoints(s)
    assert len(calls) == 1
    second = raw_waypoints(s)
    assert len(calls) == 1
    assert np.array_equal(first, second)
    second[0] = 99.0  # the caller's copy: the cache is not affected
    assert np.array_equal(raw_waypoints(s), first)


def test_disk_cache_hit_does_not_replan(monkeypatch, tmp_path):
    s = random_scenario(6)
    first = plan_path(s)
    files = list((tmp_path / "plans").glob("*.npy"))
    assert len(files) == 1
    assert not list((tmp_path / "plans").glob("*.tmp"))
    umask = os.umask(0)
    os.umask(umask)
    assert files[0].stat().st_mode & 0o777 == 0o666 & ~umask  # shareable, as any output
    planner.clear_memory_cache()

    def fail(*args, **kwargs):
        raise AssertionError("replanned despite a disk-cache entry")

    monkeypatch.setattr(planner, "_astar", fail)
    renamed = Scenario(
        name="another-name",
        bounds=s.bounds,
        start=s.start,
        goal=s.goal,
        buffer=s.buffer,
        obstacles=s.obstacles,
    )
    assert np.array_equal(plan_path(renamed), first)


def test_cache_key_depends_on_content_and_config():
    s = random_scenario(8)
    key = planner.cache_key(s, PlannerConfig())
    assert key == planner.cache_key(random_scenario(8), PlannerConfig(cache_dir="/elsewhere"))
    assert key != planner.cache_key(s, PlannerConfig(resolution_m=10.0))
    moved = make(s.obstacles, goal=(2000.0, 1800.0, 210.0))
    assert key != planner.cache_key(moved, PlannerConfig())
    assert key != planner.cache_key(make(s.obstacles[1:]), PlannerConfig())


def test_uncreatable_cache_dir_disables_disk_cache(monkeypatch, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    monkeypatch.setenv(planner.CACHE_ENV_VAR, str(blocker / "plans"))
    s = make([])
    path = plan_path(s)
    assert_valid(s, path)


def test_corrupt_cache_file_is_ignored(tmp_path):
    s = make([])
    key = planner.cache_key(s, PlannerConfig())
    (tmp_path / "plans").mkdir()
    (tmp_path / "plans" / f"{key}.npy").write_bytes(b"not a numpy file")
    assert_valid(s, plan_path(s))


def test_raw_waypoints_returns_scenario_track(monkeypatch):
    track = ((0.0, 0.0, 20.0), (1000.0, 1000.0, 150.0), (2000.0, 1800.0, 200.0))
    s = make([Cylinder(center=(1000.0, 1000.0), radius=50.0, z=(0.0, 100.0))], waypoints=track)

    def fail(*args, **kwargs):
        raise AssertionError("planned although the scenario has waypoints")

    monkeypatch.setattr(planner, "_plan_uncached", fail)
    out = raw_waypoints(s)
    assert out.shape == (3, 3)
    assert np.array_equal(out, np.asarray(track))


def test_raw_waypoints_plans_without_track():
    s = random_scenario(9)
    assert np.array_equal(raw_waypoints(s), plan_path(s, NO_CACHE))


def test_config_validation():
    with pytest.raises(ValueError, match="resolution_m"):
        PlannerConfig(resolution_m=0.0)
    with pytest.raises(ValueError, match="margin_m"):
        PlannerConfig(margin_m=-1.0)


def heapq_astar(grid, goal, start_links, goal_links):
    """The grid search written plainly (heapq, dicts): the reference for the compiled one."""
    import heapq
    import math

    _, sy, sz = grid.shape
    steps = [(di * sy * sz + dj * sz + dk, grid.pitch * math.sqrt(di * di + dj * dj + dk * dk), n)
             for n, (di, dj, dk) in enumerate(planner._STEPS)]
    pts = grid.coords(np.arange(grid.free.size))
    heur = np.sqrt(((pts - goal) ** 2).sum(axis=-1))
    g, parent, done = dict(start_links), dict.fromkeys(start_links, -1), set()
    heap = [(g[c] + heur[c], heur[c], c) for c in start_links]
    heapq.heapify(heap)
    best, last = math.inf, -1
    while heap:
        _, _, u = heapq.heappop(heap)
        if u == -1:
            path = [last]
            while parent[path[-1]] != -1:
                path.append(parent[path[-1]])
            return path[::-1]
        if u in done:
            continue
        done.add(u)
        if u in goal_links and g[u] + goal_links[u] < best:
            best, last = g[u] + goal_links[u], u
            heapq.heappush(heap, (best, 0.0, -1))
        for off, step, n in steps:
            v = u + off
            if not grid.free[v] or v in done or grid.blocked[u] >> n & 1:
                continue
            if g[u] + step < g.get(v, math.inf):
                g[v], parent[v] = g[u] + step, u
                heapq.heappush(heap, (g[v] + heur[v], heur[v], v))
    return None


@pytest.mark.parametrize("seed", range(30))
def test_the_compiled_search_returns_the_plain_searchs_path(seed):
    # Random free cells and unsafe edges, start and goal links at opposite ends: long paths
    # with many equal-length rivals, so any change in the queue's order shows.
    rng = np.random.default_rng(seed)
    n = (int(rng.integers(8, 25)), int(rng.integers(3, 15)), int(rng.integers(1, 10)))
    shape = tuple(m + 2 for m in n)
    pitch = float(rng.choice([1.0, 5.0, 20.0]))
    axes = tuple(pitch * np.arange(-1, m + 1, dtype=float) for m in n)
    free = np.zeros(shape, dtype=bool)
    free[1:-1, 1:-1, 1:-1] = rng.random(n) < rng.uniform(0.6, 1.0)
    blocked = (rng.random(shape) < 0.2) * rng.integers(0, 2**26, size=shape)
    grid = planner._Grid(pitch, axes, shape, np.zeros(free.size), free.ravel(),
                         blocked.astype(np.uint32).ravel())
    x = np.arange(free.size) // (shape[1] * shape[2])
    first, last = (np.flatnonzero(grid.free & (x == i)) for i in (1, n[0]))
    if not (first.size and last.size):
        return
    start_links = {int(c): float(rng.uniform(0, pitch)) for c in rng.choice(first, 3)}
    goal_links = {int(c): float(rng.uniform(0, pitch)) for c in rng.choice(last, 3)}
    goal = grid.coords(np.array([next(iter(goal_links))]))[0] + rng.uniform(0, pitch, 3)
    path = planner._astar(grid, goal, start_links, goal_links)
    assert path == heapq_astar(grid, goal, start_links, goal_links)


def test_edge_classification_against_dense_sampling():
    """Every edge between free cells is blocked iff it really comes closer than the buffer.

    Sound: no kept edge has a sample closer than ``buffer``. Complete up to the check
    resolution: every edge keeping ``buffer + edge_check_m / 2`` (plus the sampling slack) is
    kept.
    """
    rng = np.random.default_rng(1)
    bounds = ((0.0, 200.0), (0.0, 200.0), (0.0, 100.0))
    obstacles: list[Obstacle] = [
        Box(min=(40.0, 40.0, 0.0), max=(80.0, 70.0, 60.0)),
        Box(min=(100.0, 20.0, 30.0), max=(130.0, 180.0, 45.0)),
        Cylinder(center=(150.0, 150.0), radius=12.0, z=(10.0, 90.0)),
        Cylinder(center=(60.0, 140.0), radius=2.5, z=(0.0, 100.0)),
        Box(min=(-20.0, 90.0, 0.0), max=(20.0, 110.0, 120.0)),  # sticks out of the bounds
    ]
    for _ in range(6):
        c = rng.uniform(0, 200, size=3)
        h = rng.uniform(2, 15, size=3)
        obstacles.append(Box(min=tuple(c - h), max=tuple(c + h)))
    s = Scenario(
        name="edges",
        bounds=bounds,
        start=(0.0, 0.0, 5.0),
        goal=(200.0, 200.0, 95.0),
        buffer=5.0,
        obstacles=tuple(obstacles),
    )
    config = PlannerConfig()
    pitch = 7.0
    grid = planner._build_grid(s, pitch, s.buffer + config.margin_m, config.edge_check_m)
    free = grid.free.reshape(grid.shape)
    blocked = grid.blocked.reshape(grid.shape)
    cells = np.argwhere(free)
    spacing = 0.1
    t = np.linspace(0.0, 1.0, int(np.ceil(pitch * np.sqrt(3) / spacing)) + 1)
    n_checked = n_blocked = 0
    for d, n, back in planner._HALF_STEPS:
        v = cells + np.asarray(d)
        ok = free[v[:, 0], v[:, 1], v[:, 2]]
        u, v = cells[ok], v[ok]
        p0 = np.stack([grid.axes[a][u[:, a]] for a in range(3)], axis=-1)
        p1 = np.stack([grid.axes[a][v[:, a]] for a in range(3)], axis=-1)
        is_blocked = (blocked[u[:, 0], u[:, 1], u[:, 2]] >> n) & 1 == 1
        # Both directions of an edge agree.
        assert np.array_equal(is_blocked, (blocked[v[:, 0], v[:, 1], v[:, 2]] >> back) & 1 == 1)
        # Edges the plain Lipschitz bound already clears must be kept; sample the rest.
        c0, c1 = s.signed_distance(p0), s.signed_distance(p1)
        easy = (c0 + c1 - np.linalg.norm(p1 - p0, axis=1)) / 2 >= s.buffer + 1e-6
        assert not is_blocked[easy].any()
        hard = ~easy
        pts = p0[hard, None, :] + t[None, :, None] * (p1 - p0)[hard, None, :]
        truth = s.signed_distance(pts).min(axis=1)
        assert np.all(truth[~is_blocked[hard]] >= s.buffer)
        assert np.all(truth[is_blocked[hard]] < s.buffer + config.edge_check_m / 2 + spacing)
        n_checked += int(hard.sum())
        n_blocked += int(is_blocked.sum())
    assert n_checked > 1000 and n_blocked > 100  # the scene really exercises the checks


def test_builtin_scenarios_come_with_packaged_plans(tmp_path, monkeypatch):
    """A fresh install (empty disk cache) does not replan the env bank or the suites."""
    from uav_spline_env import planner
    from uav_spline_env.scenarios import TEST_SEEDS, TRAIN_SEEDS, paper_like, suite

    monkeypatch.setenv("UAV_SPLINE_CACHE_DIR", str(tmp_path))
    planner.clear_memory_cache()

    def no_planning(*args, **kwargs):
        raise AssertionError("planned a built-in scenario")

    monkeypatch.setattr(planner, "_plan_uncached", no_planning)
    for sc in [paper_like(TRAIN_SEEDS[0]), paper_like(TEST_SEEDS[5]), *suite("default")]:
        wp = planner.raw_waypoints(sc)
        np.testing.assert_array_equal(wp[0], sc.start)
        np.testing.assert_array_equal(wp[-1], sc.goal)


def test_an_airspace_too_large_for_the_grid_is_planned_coarser(caplog):
    # At 20 m the airspace needs more cells than allowed: the planner starts from 40 m
    # rather than refusing (a 20 km mission at the default max_cells is the real case).
    from uav_spline_env.scenarios import wall_gap

    scenario = wall_gap()
    config = PlannerConfig(max_cells=60_000, use_cache=False)
    with caplog.at_level("WARNING", logger="uav_spline_env.planner"):
        path = plan_path(scenario, config)
    assert "planning from 40 m" in caplog.text
    np.testing.assert_allclose(path[[0, -1]], [scenario.start, scenario.goal])
    assert scenario.signed_distance(path).min() >= scenario.buffer
    with pytest.raises(PlanningError, match="no grid fits"):
        plan_path(scenario, PlannerConfig(max_cells=8, use_cache=False))


def test_an_airspace_of_astronomic_size_is_refused_not_allocated():
    huge = Scenario(name="huge", bounds=((0, 1e12), (0, 1e12), (0, 1e12)), start=(10, 10, 50),
                    goal=(1e11, 1e11, 50), buffer=5.0,
                    obstacles=(Cylinder(center=(500.0, 500.0), radius=50.0, z=(0.0, 200.0)),))
    with pytest.raises(PlanningError, match="waypoints at max_spacing_m=100, more than 100000"):
        plan_path(huge, NO_CACHE)
    # No pitch finer than the grid budget allows is tried.
    pitches = planner._resolutions(PlannerConfig(), huge)
    assert all(planner._n_cells(huge, p) <= PlannerConfig().max_cells for p in pitches[1:])
    # A track that already has more points than that (a dense file track) is kept as it is.
    t = np.linspace(0.0, 1.0, 120_001)[:, None]
    dense = t * np.array([2000.0, 1800.0, 180.0])
    assert len(planner.densify(dense, PlannerConfig().max_spacing_m)) == 120_001

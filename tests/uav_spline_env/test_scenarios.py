"""Scenario generators, fixed layouts, suites and the RL seed bank."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from uav_spline_env import scenarios as S
from uav_spline_env.io import (
    ScenarioError,
    load_scenario,
    save_scenario,
    scenario_from_dict,
    scenario_to_dict,
)
from uav_spline_env.planner import raw_waypoints
from uav_spline_env.world import Box, Cylinder, Scenario

ALL = S.suite("default")


def corridor_coords(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fraction along the S-T line ``(n,)`` and lateral offset from it, m ``(n,)``."""
    s, g = np.asarray(S.START[:2]), np.asarray(S.GOAL[:2])
    d = g - s
    length = np.hypot(*d)
    u = d / length
    rel = np.asarray(xy, dtype=float) - s
    return rel @ u / length, rel @ np.array([-u[1], u[0]])


def centre_xy(o: Cylinder | Box) -> tuple[float, float]:
    if isinstance(o, Cylinder):
        return o.center
    return (0.5 * (o.min[0] + o.max[0]), 0.5 * (o.min[1] + o.max[1]))


def segment_points(a: tuple, b: tuple, n: int = 2000) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[:, None]
    return np.asarray(a, dtype=float) + t * (np.subtract(b, a))


# --- suites ----------------------------------------------------------------------------------


def test_suite_names() -> None:
    assert set(S.SUITES) == {"paper5", "layouts", "default"}
    paper5 = [s.name for s in S.suite("paper5")]
    layouts = [s.name for s in S.suite("layouts")]
    assert paper5 == [f"paper-like-0{i}" for i in range(1, 6)]
    assert layouts == ["city-grid", "tower-field", "wall-gap"]
    assert [s.name for s in ALL] == paper5 + layouts
    assert len(set(s.name for s in ALL)) == len(ALL)


def test_unknown_suite() -> None:
    with pytest.raises(ValueError) as info:
        S.suite("nope")
    msg = str(info.value)
    assert isinstance(info.value, ScenarioError)
    assert "\n" not in msg and "'nope'" in msg
    for name in S.SUITES:
        assert name in msg


def test_suites_are_deterministic() -> None:
    assert S.suite("default") == ALL


# --- properties every suite scenario must have -----------------------------------------------


@pytest.mark.parametrize("scenario", ALL, ids=lambda s: s.name)
def test_paper_airspace(scenario: Scenario) -> None:
    assert scenario.bounds == ((0.0, 2000.0), (0.0, 2000.0), (0.0, 500.0))
    assert scenario.start == (0.0, 0.0, 20.0)
    assert scenario.goal == (2000.0, 1800.0, 200.0)
    assert scenario.buffer == 5.0
    assert scenario.waypoints is None
    assert len(scenario.obstacles) > 0


@pytest.mark.parametrize("scenario", ALL, ids=lambda s: s.name)
def test_valid_through_io(scenario: Scenario) -> None:
    assert scenario_from_dict(scenario_to_dict(scenario), source=scenario.name) == scenario


@pytest.mark.parametrize("scenario", ALL, ids=lambda s: s.name)
def test_start_goal_clearance(scenario: Scenario) -> None:
    d = scenario.signed_distance(np.array([scenario.start, scenario.goal]))
    assert (d >= scenario.buffer + S.ENDPOINT_MARGIN).all()


@pytest.mark.parametrize("scenario", ALL, ids=lambda s: s.name)
def test_obstacles_inside_bounds_and_on_ground(scenario: Scenario) -> None:
    (x0, x1), (y0, y1), (z0, z1) = scenario.bounds
    for o in scenario.obstacles:
        if isinstance(o, Cylinder):
            (cx, cy), r = o.center, o.radius
            assert x0 <= cx - r and cx + r <= x1 and y0 <= cy - r and cy + r <= y1
            assert o.z[0] == 0.0 and o.z[1] <= z1 and r > 0
        else:
            assert x0 <= o.min[0] < o.max[0] <= x1 and y0 <= o.min[1] < o.max[1] <= y1
            assert o.min[2] == 0.0 and o.max[2] <= z1


@pytest.mark.parametrize("scenario", ALL, ids=lambda s: s.name)
def test_straight_line_is_blocked(scenario: Scenario) -> None:
    """The obstacles matter: the straight start-goal segment violates the buffer."""
    d = scenario.signed_distance(segment_points(scenario.start, scenario.goal))
    assert d.min() < scenario.buffer


# --- paper_like ------------------------------------------------------------------------------


def test_paper_like_deterministic_per_seed() -> None:
    assert S.paper_like(7) == S.paper_like(7)
    assert S.paper_like(7).obstacles != S.paper_like(8).obstacles
    assert S.paper_like(3, n_obstacles=12) == S.paper_like(3, n_obstacles=12)


def test_paper_like_name_and_count() -> None:
    assert S.paper_like(3).name == "paper-like-03"
    assert S.paper_like(1234).name == "paper-like-1234"
    assert len(S.paper_like(3, n_obstacles=12).obstacles) == 12
    assert S.paper_like(3, n_obstacles=0).obstacles == ()
    counts = [len(S.paper_like(seed).obstacles) for seed in range(1, 41)]
    assert all(20 <= c <= 30 for c in counts)
    with pytest.raises(ValueError):
        S.paper_like(1, n_obstacles=-1)


def test_paper_like_shapes_and_sizes() -> None:
    kinds = {Cylinder: 0, Box: 0}
    for seed in range(1, 41):
        for o in S.paper_like(seed).obstacles:
            kinds[type(o)] += 1
            if isinstance(o, Cylinder):
                assert 15.0 <= o.radius <= 60.0 and 80.0 <= o.z[1] <= 450.0
            else:
                sides = np.subtract(o.max, o.min)
                assert (40.0 - 1e-9 <= sides[:2]).all() and (sides[:2] <= 200.0 + 1e-9).all()
                assert 40.0 <= o.max[2] <= 400.0
    assert kinds[Cylinder] > 0.25 * sum(kinds.values())
    assert kinds[Box] > 0.45 * sum(kinds.values())


def test_paper_like_leaves_headroom() -> None:
    """Every obstacle is lower than the ceiling minus the buffer: a way over always exists."""
    for seed in range(1, 41):
        sc = S.paper_like(seed)
        top = max(o.z[1] if isinstance(o, Cylinder) else o.max[2] for o in sc.obstacles)
        assert top + 2 * sc.buffer < sc.bounds[2][1]


def test_paper_like_corridor_bias() -> None:
    xy = np.array([centre_xy(o) for seed in range(1, 41) for o in S.paper_like(seed).obstacles])
    t, w = corridor_coords(xy)
    near = (np.abs(w) <= 250.0) & (t >= 0.1) & (t <= 0.9)
    # ~70 % are drawn there; uniformly placed ones would land there only ~27 % of the time.
    assert near.mean() > 0.65


def test_paper_like_endpoint_margin_many_seeds() -> None:
    for seed in list(range(1, 21)) + list(S.TEST_SEEDS[:10]):
        sc = S.paper_like(seed)
        d = sc.signed_distance(np.array([sc.start, sc.goal]))
        assert (d >= sc.buffer + S.ENDPOINT_MARGIN).all(), seed


# --- fixed layouts ---------------------------------------------------------------------------


def test_layouts_have_no_randomness() -> None:
    assert S.city_grid() == S.city_grid()
    assert S.tower_field() == S.tower_field()
    assert S.wall_gap() == S.wall_gap()


def test_city_grid_streets() -> None:
    boxes = S.city_grid().obstacles
    assert all(isinstance(b, Box) for b in boxes) and len(boxes) == 64
    for axis in (0, 1):
        spans = sorted({(b.min[axis], b.max[axis]) for b in boxes})
        streets = [nxt[0] - cur[1] for cur, nxt in zip(spans, spans[1:], strict=False)]
        assert all(60.0 <= s <= 100.0 for s in streets), streets
    heights = {b.max[2] for b in boxes}
    assert len(heights) > 5 and max(heights) < 500.0


def test_tower_field() -> None:
    towers = S.tower_field().obstacles
    assert all(isinstance(c, Cylinder) for c in towers) and len(towers) >= 40
    assert all(15.0 <= c.radius <= 45.0 for c in towers)
    xy = np.array([c.center for c in towers])
    t, w = corridor_coords(xy)
    assert (np.abs(w) <= 300.0 + 1.0).all() and t.min() < 0.2 and t.max() > 0.8


def test_wall_gap_only_way_is_the_gap() -> None:
    sc = S.wall_gap()
    x = 0.5 * sum(S.WALL_X)
    ys, zs = np.meshgrid(np.linspace(0, 2000, 401), np.linspace(0, 500, 101), indexing="ij")
    plane = np.stack([np.full_like(ys, x), ys, zs], axis=-1)
    free = sc.signed_distance(plane) >= sc.buffer
    g0, g1 = S.WALL_GAP_Y
    assert free.any()
    assert ((ys[free] > g0) & (ys[free] < g1)).all()  # free only inside the gap
    assert free[(ys > g0 + 10) & (ys < g1 - 10)].all()  # and the whole gap height is free
    # the wall reaches the ceiling: no way over it
    top = np.array([[x, y, 500.0] for y in np.linspace(0, g0, 50)])
    assert (sc.signed_distance(top) <= 0).all()
    assert 55.0 <= g1 - g0 <= 65.0


def test_wall_gap_passable_through_gap() -> None:
    """start -> gap entrance -> gap exit -> goal, a polyline with clearance >= buffer."""
    sc = S.wall_gap()
    y = 0.5 * sum(S.WALL_GAP_Y)
    pts = [sc.start, (S.WALL_X[0] - 30, y, 150.0), (S.WALL_X[1] + 30, y, 150.0), sc.goal]
    path = np.concatenate([segment_points(a, b) for a, b in zip(pts, pts[1:], strict=False)])
    assert sc.signed_distance(path).min() >= sc.buffer


# --- RL bank ---------------------------------------------------------------------------------


def test_seed_splits_disjoint() -> None:
    train, test, paper5 = set(S.TRAIN_SEEDS), set(S.TEST_SEEDS), set(S.PAPER5_SEEDS)
    assert not train & test and not train & paper5 and not test & paper5
    assert len(train) == 8000 and len(test) == 1000 and paper5 == {1, 2, 3, 4, 5}


def test_bank() -> None:
    train = S.bank("train", 3)
    test = S.bank("test", 2)
    assert [s.name for s in train] == ["paper-like-1000", "paper-like-1001", "paper-like-1002"]
    assert [s.name for s in test] == ["paper-like-9000", "paper-like-9001"]
    assert train[0] == S.paper_like(1000)
    assert S.bank("test", 0) == []
    assert not {s.name for s in S.bank("train", 20)} & {s.name for s in S.bank("test", 20)}


def test_mixed_split_alternates_paper_like_and_mixed_layouts() -> None:
    names = [s.name for s in S.bank("train-mixed", 4)]
    assert names == ["paper-like-1000", "mixed-100000", "paper-like-1001", "mixed-100001"]
    assert len(S.SPLITS["train-mixed"]) == 2 * len(S.MIXED_SEEDS)
    assert not set(S.MIXED_SEEDS) & (set(S.TRAIN_SEEDS) | set(S.TEST_SEEDS))


@pytest.mark.parametrize("seed", [100_000, 100_001, 100_002, 100_003, 100_004, 100_005])
def test_mixed_layout_is_deterministic_and_valid(seed: int, tmp_path) -> None:
    s = S.mixed_layout(seed)
    assert s == S.mixed_layout(seed) and s.name == f"mixed-{seed}"
    save_scenario(s, tmp_path / "s.json")
    assert load_scenario(tmp_path / "s.json") == s  # a valid file, exactly round-tripped
    ends = np.array([s.start, s.goal])
    if s.obstacles:
        assert s.field.distances(ends).min() >= s.buffer + 1.0
    assert (s.bounds_distance(ends) > 0).all()
    if s.waypoints is None:
        raw_waypoints(s)  # plannable


@pytest.mark.parametrize(("split", "n"), [("val", 1), ("train", -1), ("test", 1001)])
def test_bank_bad_arguments(split: str, n: int) -> None:
    with pytest.raises(ValueError, match="bank: "):
        S.bank(split, n)


# --- writing -------------------------------------------------------------------------------


def test_write_suite(tmp_path: Path) -> None:
    out = tmp_path / "new" / "dir"
    paths = S.write_suite("layouts", out)
    assert [p.name for p in paths] == ["city-grid.json", "tower-field.json", "wall-gap.json"]
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in paths)
    assert [load_scenario(p) for p in paths] == S.suite("layouts")


def test_write_suite_unknown_name(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="unknown name"):
        S.write_suite("nope", tmp_path)
    assert list(tmp_path.iterdir()) == []


# --- plannable (only once uav_spline_env.planner exists) ------------------------------------


@pytest.mark.skipif(
    importlib.util.find_spec("uav_spline_env.planner") is None,
    reason="uav_spline_env.planner not written yet",
)
@pytest.mark.parametrize("scenario", ALL, ids=lambda s: s.name)
def test_suite_is_plannable(scenario: Scenario) -> None:
    """The planner finds a track with clearance >= buffer (no caches: nothing written)."""
    from uav_spline_env.planner import PlannerConfig, raw_waypoints

    w = np.asarray(raw_waypoints(scenario, PlannerConfig(use_cache=False)), dtype=float)
    assert w.ndim == 2 and w.shape[1] == 3 and len(w) >= 2
    assert np.allclose(w[0], scenario.start) and np.allclose(w[-1], scenario.goal)
    path = np.concatenate([segment_points(a, b, 200) for a, b in zip(w, w[1:], strict=False)])
    assert scenario.signed_distance(path).min() >= scenario.buffer


def test_scenario_sources_folder_file_suite(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert [src for _, src in S.scenario_sources("paper5")] == ["suite paper5"] * 5
    # An existing folder wins over a suite of the same name: the CLI and the envs agree.
    Path("layouts").mkdir()
    with pytest.raises(ScenarioError, match="shadows the suite 'layouts'"):
        S.scenario_sources("layouts")
    S.save_scenario(S.paper_like(2), Path("layouts") / "b.json")
    S.save_scenario(S.paper_like(1), Path("layouts") / "a.json")
    pairs = S.scenario_sources("layouts", "--scenarios")
    assert [s.name for s, _ in pairs] == ["paper-like-01", "paper-like-02"]
    assert [src for _, src in pairs] == ["layouts/a.json", "layouts/b.json"]
    assert [s.name for s, _ in S.scenario_sources("layouts/b.json")] == ["paper-like-02"]
    S.save_scenario(S.paper_like(2), Path("layouts") / "c.json")
    with pytest.raises(ScenarioError, match="^--scenarios: scenario name 'paper-like-02' is "
                       "used by both layouts/b.json and layouts/c.json"):
        S.scenario_sources("layouts", "--scenarios")
    with pytest.raises(ScenarioError, match="^scenarios: empty"):
        S.scenario_sources("")
    with pytest.raises(ScenarioError, match="^scenarios: 'nope' is not a folder"):
        S.scenario_sources("nope")

"""Scenario generators, fixed layouts, named suites and the seeded bank for RL.

Every scenario here uses the paper's airspace: bounds ``[0, 2000] x [0, 2000] x [0, 500]`` m,
start ``(0, 0, 20)``, goal ``(2000, 1800, 200)``, buffer 5 m. All obstacles stand on the ground
(``z_min = 0``) and lie inside the bounds.

* :func:`paper_like` — random towers (cylinders) and buildings (boxes), biased toward the
  start-goal corridor; deterministic per seed. Every obstacle is lower than the 500 m ceiling
  (cylinders <= 450 m, boxes <= 400 m), so flying over the top is always possible.
* :func:`city_grid`, :func:`tower_field`, :func:`wall_gap` — fixed layouts, no randomness.
* :data:`SUITES` / :func:`suite` — ``"paper5"`` (``paper_like`` seeds 1-5), ``"layouts"``,
  ``"default"`` (both).
* :func:`scenario_sources` — what a scenarios argument names: a folder, a file or a suite
  (one rule for ``uav-spline compare --scenarios`` and the envs' ``scenarios=``).
* :func:`mixed_layout` — layouts of mixed kinds outside the paper's airspace: their own
  airspace (100 m to 5 km across), start, goal, buffer, obstacles (floating ones too) and,
  in about a third, their own waypoint track; deterministic per seed.
* :data:`TRAIN_SEEDS` / :data:`TEST_SEEDS` / :data:`SPLITS` / :func:`bank` — RL policies train on
  ``paper_like(seed)`` for seeds in ``TRAIN_SEEDS`` (1000-8999) and are evaluated on
  ``TEST_SEEDS`` (9000-9999). ``paper5`` uses seeds 1-5, disjoint from both. The
  ``"train-mixed"`` split alternates ``paper_like`` training seeds with ``mixed_layout`` seeds
  of :data:`MIXED_SEEDS`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from uav_spline_env.io import ScenarioError, load_scenario, save_scenario
from uav_spline_env.planner import PlanningError, raw_waypoints
from uav_spline_env.world import Box, Cylinder, Obstacle, ObstacleField, Scenario

__all__ = [
    "BOUNDS",
    "BUFFER",
    "GOAL",
    "MIXED_SEEDS",
    "SPLITS",
    "START",
    "SUITES",
    "TEST_SEEDS",
    "TRAIN_SEEDS",
    "bank",
    "bank_scenario",
    "city_grid",
    "default_suite",
    "mixed_layout",
    "paper_like",
    "random_layout",
    "scenario_sources",
    "suite",
    "tower_field",
    "wall_gap",
    "write_suite",
]

logger = logging.getLogger(__name__)

BOUNDS: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] = (
    (0.0, 2000.0),
    (0.0, 2000.0),
    (0.0, 500.0),
)
START: tuple[float, float, float] = (0.0, 0.0, 20.0)
GOAL: tuple[float, float, float] = (2000.0, 1800.0, 200.0)
BUFFER = 5.0

#: Extra margin (m) beyond the buffer kept free around start and goal by the generators.
ENDPOINT_MARGIN = 30.0

TRAIN_SEEDS = range(1000, 9000)
TEST_SEEDS = range(9000, 10000)
#: Seeds of :func:`mixed_layout` in the ``"train-mixed"`` split.
MIXED_SEEDS = range(100_000, 108_000)
#: The RL splits by name: bank keys, a ``paper_like`` seed or ``("mixed", seed)``
#: (:func:`bank_scenario`).
SPLITS: dict[str, Sequence[int | tuple[str, int]]] = {
    "train": TRAIN_SEEDS,
    "test": TEST_SEEDS,
    "train-mixed": tuple(key for pair in zip(TRAIN_SEEDS, MIXED_SEEDS, strict=True)
                         for key in (pair[0], ("mixed", pair[1]))),
}
PAPER5_SEEDS = range(1, 6)

# paper_like parameters (metres unless noted).
_N_OBSTACLES = (20, 30)  # inclusive range of the default count
_P_CYLINDER = 0.4  # share of towers; the rest are buildings
_P_CORRIDOR = 0.7  # share centred near the start-goal line
_CORRIDOR_HALF_WIDTH = 250.0  # lateral offset from the S-T line, |v| <= this
_CORRIDOR_SPAN = (0.1, 0.9)  # fraction of the way from start to goal
_CYL_RADIUS = (15.0, 60.0)
_CYL_HEIGHT = (80.0, 450.0)
_BOX_FOOTPRINT = (40.0, 200.0)
_BOX_HEIGHT = (40.0, 400.0)
_MAX_DRAWS = 1000  # per obstacle, before giving up


def _corridor_frame() -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Start ``(2,)``, unit direction ``(2,)``, unit left normal ``(2,)``, S-T length in xy."""
    s = np.asarray(START[:2])
    d = np.asarray(GOAL[:2]) - s
    length = float(np.hypot(*d))
    u = d / length
    return s, u, np.array([-u[1], u[0]]), length


def _inside_bounds(o: Obstacle) -> bool:
    (x0, x1), (y0, y1), (z0, z1) = BOUNDS
    if isinstance(o, Cylinder):
        (cx, cy), r = o.center, o.radius
        return x0 <= cx - r and cx + r <= x1 and y0 <= cy - r and cy + r <= y1 and o.z[1] <= z1
    lo, hi = o.min, o.max
    return (
        x0 <= lo[0] and hi[0] <= x1 and y0 <= lo[1] and hi[1] <= y1 and z0 <= lo[2] and hi[2] <= z1
    )


def _keeps_endpoints_clear(o: Obstacle, margin: float = ENDPOINT_MARGIN) -> bool:
    """True when start and goal are at least ``BUFFER + margin`` from obstacle ``o``."""
    d = ObstacleField([o]).distances(np.array([START, GOAL], dtype=float))  # (2, 1)
    return bool((d >= BUFFER + margin).all())


def _scenario(name: str, obstacles: list[Obstacle]) -> Scenario:
    return Scenario(
        name=name,
        bounds=BOUNDS,
        start=START,
        goal=GOAL,
        buffer=BUFFER,
        obstacles=tuple(obstacles),
    )


def paper_like(seed: int, n_obstacles: int | None = None) -> Scenario:
    """A random scenario in the paper's airspace, deterministic per ``seed``.

    About 40 % of the obstacles are vertical cylinders (towers: radius 15-60 m, height
    80-450 m), the rest boxes (buildings: footprint sides 40-200 m, height 40-400 m), all on the
    ground. About 70 % are centred within 250 m laterally of the start-goal line, between 10 %
    and 90 % of the way; the rest are centred uniformly. An obstacle that would leave the bounds
    or come within ``buffer + 30`` m of the start or goal is redrawn. Obstacles may overlap.

    Parameters
    ----------
    seed : int
        Seed for ``numpy.random.default_rng``.
    n_obstacles : int, optional
        Number of obstacles (>= 0); default a seeded draw in 20-30.

    Returns
    -------
    Scenario
        Named ``f"paper-like-{seed:02d}"``.
    """
    rng = np.random.default_rng(seed)
    if n_obstacles is None:
        n_obstacles = int(rng.integers(_N_OBSTACLES[0], _N_OBSTACLES[1] + 1))
    if n_obstacles < 0:
        raise ValueError(f"n_obstacles must be >= 0, got {n_obstacles}")
    s, u, v, length = _corridor_frame()
    (x0, x1), (y0, y1), _ = BOUNDS
    obstacles: list[Obstacle] = []
    for i in range(n_obstacles):
        for _ in range(_MAX_DRAWS):
            if rng.random() < _P_CORRIDOR:
                t = rng.uniform(*_CORRIDOR_SPAN) * length
                w = rng.uniform(-_CORRIDOR_HALF_WIDTH, _CORRIDOR_HALF_WIDTH)
                cx, cy = s + t * u + w * v
            else:
                cx, cy = rng.uniform(x0, x1), rng.uniform(y0, y1)
            o: Obstacle
            if rng.random() < _P_CYLINDER:
                r = rng.uniform(*_CYL_RADIUS)
                h = rng.uniform(*_CYL_HEIGHT)
                o = Cylinder(center=(float(cx), float(cy)), radius=float(r), z=(0.0, float(h)))
            else:
                a, b = rng.uniform(*_BOX_FOOTPRINT, size=2)
                h = rng.uniform(*_BOX_HEIGHT)
                o = Box(
                    min=(float(cx - a / 2), float(cy - b / 2), 0.0),
                    max=(float(cx + a / 2), float(cy + b / 2), float(h)),
                )
            if _inside_bounds(o) and _keeps_endpoints_clear(o):
                obstacles.append(o)
                break
        else:  # pragma: no cover - the acceptance region is large
            raise RuntimeError(f"paper_like({seed}): could not place obstacle {i}")
    logger.debug("paper_like(%d): %d obstacles", seed, len(obstacles))
    return _scenario(f"paper-like-{seed:02d}", obstacles)


def _inner_point(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray,
                 margin: float) -> tuple[float, float, float]:
    """A point at least ``margin`` inside the bounds (per axis, capped at a quarter of it)."""
    m = np.minimum(margin, (hi - lo) / 4)
    return tuple(float(v) for v in rng.uniform(lo + m, hi - m))


def _mixed_obstacle(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray) -> Obstacle:
    """A cylinder or box sized relative to the airspace, full-height or floating."""
    size = hi - lo
    z0 = float(lo[2] + (0.0 if rng.random() < 0.7 else rng.uniform(0, 0.6) * size[2]))
    z1 = float(rng.uniform(z0 + 0.1 * size[2], hi[2] + 0.2 * size[2]))
    scale = min(size[0], size[1]) * float(np.exp(rng.uniform(np.log(0.005), np.log(0.15))))
    if rng.random() < 0.5:
        c = rng.uniform(lo[:2], hi[:2])
        return Cylinder(center=(float(c[0]), float(c[1])), radius=float(scale), z=(z0, z1))
    c = rng.uniform(lo[:2], hi[:2])
    half = scale * rng.uniform(0.3, 1.5, 2)
    return Box(min=(float(c[0] - half[0]), float(c[1] - half[1]), z0),
               max=(float(c[0] + half[0]), float(c[1] + half[1]), z1))


def random_layout(name: str, rng: np.random.Generator) -> Scenario:
    """A layout of a random kind, drawn from ``rng`` (see :func:`mixed_layout`).

    The airspace is 100 m to 5 km across (log-uniform per axis) and 30 to 600 m tall, in 30 %
    of cases away from the origin; start and goal anywhere inside (5 % of the smaller side
    from the walls); buffer 0, 2, 5 (twice as likely), 10 or 20 m; up to 40 cylinders and boxes
    from 0.5 % to 15 % of the smaller side, 70 % standing on the floor, the rest floating, any
    of them possibly taller than the airspace; an obstacle within ``buffer + 1`` m of start or
    goal is dropped. In 35 % of cases the scenario gives its own track (start, up to 18 points
    anywhere inside, goal), which may cross obstacles; otherwise a layout the planner cannot
    solve is drawn again.
    """
    while True:
        xy = np.exp(rng.uniform(np.log(100.0), np.log(5000.0), 2))
        height = float(np.exp(rng.uniform(np.log(30.0), np.log(600.0))))
        lo, hi = np.zeros(3), np.array([xy[0], xy[1], height])
        if rng.random() < 0.3:
            shift = rng.uniform(-5000, 5000, 3) * np.array([1, 1, 0.1])
            lo, hi = lo + shift, hi + shift
        buffer = float(rng.choice([0.0, 2.0, 5.0, 5.0, 10.0, 20.0]))
        margin = 0.05 * float(min(xy))
        start, goal = _inner_point(rng, lo, hi, margin), _inner_point(rng, lo, hi, margin)
        bounds = tuple((float(a), float(b)) for a, b in zip(lo, hi, strict=True))
        ends = np.array([start, goal])
        obstacles = []
        for _ in range(int(rng.integers(0, 41))):
            o = _mixed_obstacle(rng, lo, hi)
            if ObstacleField([o]).distances(ends).min() >= buffer + 1.0:
                obstacles.append(o)
        waypoints = None
        if rng.random() < 0.35:
            inner = [_inner_point(rng, lo, hi, margin) for _ in range(int(rng.integers(0, 19)))]
            waypoints = (start, *inner, goal)
        scenario = Scenario(name, bounds, start, goal, buffer, tuple(obstacles), waypoints)
        if waypoints is not None:
            return scenario
        try:
            raw_waypoints(scenario)
        except PlanningError:  # no path through this layout: draw another
            continue
        return scenario


def mixed_layout(seed: int) -> Scenario:
    """A layout of a random kind outside the paper's airspace, deterministic per ``seed``.

    What :func:`random_layout` draws from ``numpy.random.default_rng(seed)``, named
    ``mixed-<seed>``: airspaces from 100 m to 5 km across, buffers from 0 to 20 m, floating
    obstacles, given waypoint tracks. Drawing one plans it (cached, like every plan).
    """
    return random_layout(f"mixed-{seed}", np.random.default_rng(seed))


def city_grid() -> Scenario:
    """An 8 x 8 grid of box buildings with streets 60-100 m wide and heights 60-380 m.

    Blocks repeat every 220 m from x, y = 120 m; block sides cycle through 160, 140, 120, 150,
    130 m (so streets are 60-100 m). Heights follow a fixed pattern. Every building is lower
    than the ceiling and the streets run through, so there are many ways across.

    Returns
    -------
    Scenario
        Named ``"city-grid"``, 64 boxes.
    """
    pitch, origin = 220.0, 120.0
    sides = (160.0, 140.0, 120.0, 150.0, 130.0)
    obstacles: list[Obstacle] = []
    for i in range(8):
        for j in range(8):
            x0 = origin + pitch * i
            y0 = origin + pitch * j
            h = 60.0 + 40.0 * ((3 * i + 5 * j) % 9)
            obstacles.append(
                Box(
                    min=(x0, y0, 0.0),
                    max=(x0 + sides[i % 5], y0 + sides[(j + 2) % 5], h),
                )
            )
    return _scenario("city-grid", obstacles)


def tower_field() -> Scenario:
    """Staggered rows of thin-to-medium towers across the start-goal corridor.

    Rows every 150 m along the start-goal line (from 250 m to 2350 m), towers every 120 m
    across it (|offset| <= 300 m, odd rows shifted by 60 m); radius 15-45 m and height
    200-480 m by a fixed pattern. Towers that would leave the bounds or crowd the start or goal
    are left out. Neighbours are >= 39 m apart surface to surface.

    Returns
    -------
    Scenario
        Named ``"tower-field"``.
    """
    s, u, v, _ = _corridor_frame()
    obstacles: list[Obstacle] = []
    k = 0
    for row in range(15):
        t = 250.0 + 150.0 * row
        shift = 60.0 if row % 2 else 0.0
        for col in range(6):
            w = -300.0 + 120.0 * col + shift
            if abs(w) > 300.0:
                continue
            cx, cy = s + t * u + w * v
            k += 1
            o = Cylinder(
                center=(round(float(cx), 1), round(float(cy), 1)),
                radius=15.0 + 10.0 * ((7 * k) % 4),
                z=(0.0, 200.0 + 40.0 * ((5 * k) % 8)),
            )
            if _inside_bounds(o) and _keeps_endpoints_clear(o):
                obstacles.append(o)
    return _scenario("tower-field", obstacles)


#: Wall of :func:`wall_gap`: x-range and the gap's y-range, m.
WALL_X = (960.0, 1020.0)
WALL_GAP_Y = (860.0, 920.0)


def wall_gap() -> Scenario:
    """A full-height wall across the airspace with one 60 m gap, plus a few other obstacles.

    The wall is four boxes at ``x`` in ``[960, 1020]`` m reaching the ceiling (z = 500 m) and
    spanning all of ``y`` except the gap ``y`` in ``[860, 920]`` m, which sits on the
    start-goal line (it crosses the wall at ``y`` of about 890 m). The gap is the only way
    through: 50 m wide once the 5 m buffer is taken off each side. Two towers and two buildings
    stand away from the gap's approaches.

    Returns
    -------
    Scenario
        Named ``"wall-gap"``.
    """
    (wx0, wx1), (g0, g1), top = WALL_X, WALL_GAP_Y, BOUNDS[2][1]
    obstacles: list[Obstacle] = [
        Box(min=(wx0, 0.0, 0.0), max=(wx1, 450.0, top)),
        Box(min=(wx0, 450.0, 0.0), max=(wx1, g0, top)),
        Box(min=(wx0, g1, 0.0), max=(wx1, 1400.0, top)),
        Box(min=(wx0, 1400.0, 0.0), max=(wx1, 2000.0, top)),
        Cylinder(center=(500.0, 700.0), radius=40.0, z=(0.0, 300.0)),
        Cylinder(center=(1500.0, 1000.0), radius=30.0, z=(0.0, 350.0)),
        Box(min=(400.0, 100.0, 0.0), max=(550.0, 250.0, 220.0)),
        Box(min=(1400.0, 1500.0, 0.0), max=(1560.0, 1620.0, 260.0)),
    ]
    return _scenario("wall-gap", obstacles)


def layouts() -> list[Scenario]:
    """The fixed layouts: city grid, tower field, wall with a gap."""
    return [city_grid(), tower_field(), wall_gap()]


def paper5() -> list[Scenario]:
    """``paper_like`` seeds 1-5."""
    return [paper_like(seed) for seed in PAPER5_SEEDS]


def default_suite() -> list[Scenario]:
    """``paper5`` followed by ``layouts``."""
    return paper5() + layouts()


SUITES: dict[str, Callable[[], list[Scenario]]] = {
    "paper5": paper5,
    "layouts": layouts,
    "default": default_suite,
}


def suite(name: str) -> list[Scenario]:
    """The scenarios of a named suite (built fresh on each call).

    Parameters
    ----------
    name : str
        One of :data:`SUITES`.

    Raises
    ------
    ScenarioError
        Unknown name (a ``ValueError``; the message lists the valid names).
    """
    if name not in SUITES:
        raise ScenarioError(f"suite: unknown name {name!r} (valid: {', '.join(sorted(SUITES))})")
    return SUITES[name]()


def scenario_sources(spec: str | Path, label: str = "scenarios") -> list[tuple[Scenario, str]]:
    """The scenarios a folder, a file or a suite name stands for, each with its source.

    A folder gives its ``*.json`` files sorted by name; an existing path wins over a suite of
    the same name (the message says so when such a folder is empty).

    Parameters
    ----------
    spec : str or Path
        Folder, scenario file or one of :data:`SUITES`.
    label : str
        What the messages call the argument (``"--scenarios"`` for the CLI).

    Returns
    -------
    list of (Scenario, str)
        Each scenario and its file (or ``"suite NAME"``).

    Raises
    ------
    ScenarioError
        Nothing matches, the folder has no scenario files, two scenarios share a name, or a
        file is invalid (one line naming the file and field).
    """
    path = Path(spec)
    name = str(spec)
    if not name.strip():
        raise ScenarioError(f"{label}: empty (give a folder, a scenario file or a suite)")
    if path.is_dir():
        files = sorted(path.glob("*.json"))
        if not files:
            shadow = f" (the folder shadows the suite {name!r})" if name in SUITES else ""
            raise ScenarioError(f"{label}: no *.json scenario files in {name}{shadow}")
        pairs = [(load_scenario(f), str(f)) for f in files]
    elif path.is_file():
        pairs = [(load_scenario(path), str(path))]
    elif name in SUITES:
        pairs = [(s, f"suite {name}") for s in suite(name)]
    else:
        raise ScenarioError(f"{label}: {name!r} is not a folder, a scenario file or a suite "
                            f"({', '.join(sorted(SUITES))})")
    seen: dict[str, str] = {}
    for s, source in pairs:
        if s.name in seen:
            raise ScenarioError(f"{label}: scenario name {s.name!r} is used by both "
                                f"{seen[s.name]} and {source}")
        seen[s.name] = source
    return pairs


def bank_scenario(key: int | tuple[str, int]) -> Scenario:
    """The scenario of a bank key: ``paper_like(key)``, or ``mixed_layout(seed)`` for
    ``("mixed", seed)``."""
    if isinstance(key, tuple):
        kind, seed = key
        if kind != "mixed":
            raise ValueError(f"bank key: unknown kind {kind!r} (valid: mixed)")
        return mixed_layout(int(seed))
    return paper_like(int(key))


def bank(split: str, n: int) -> list[Scenario]:
    """The first ``n`` scenarios of an RL split, in order.

    Parameters
    ----------
    split : {"train", "test", "train-mixed"}
        ``"train"`` is ``paper_like`` over :data:`TRAIN_SEEDS`, ``"test"`` over
        :data:`TEST_SEEDS`; ``"train-mixed"`` alternates ``paper_like(TRAIN_SEEDS[i])`` and
        ``mixed_layout(MIXED_SEEDS[i])``.
    n : int
        How many, ``0 <= n <= len(SPLITS[split])``.
    """
    keys = SPLITS.get(split)
    if keys is None:
        raise ValueError(f"bank: unknown split {split!r} (valid: {', '.join(sorted(SPLITS))})")
    if not 0 <= n <= len(keys):
        raise ValueError(f"bank: n must be in 0..{len(keys)} for split {split!r}, got {n}")
    return [bank_scenario(key) for key in keys[:n]]


def write_suite(name: str, out_dir: str | Path) -> list[Path]:
    """Write every scenario of a suite as ``<out_dir>/<scenario.name>.json``.

    Parameters
    ----------
    name : str
        Suite name (see :func:`suite`).
    out_dir : str or Path
        Created if missing.

    Returns
    -------
    list of Path
        The files written, in suite order.
    """
    scenarios = suite(name)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for scenario in scenarios:
        path = out / f"{scenario.name}.json"
        save_scenario(scenario, path)
        paths.append(path)
    logger.info("wrote %d scenarios of suite %r to %s", len(paths), name, out)
    return paths

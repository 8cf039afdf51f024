"""Fresh scenario files of mixed kinds, drawn from a seed: an unseen set on demand.

Each file draws its own airspace (100 m to 5 km across, 30 to 600 m tall), start and goal,
buffer (0 to 20 m) and up to 40 cylinders and boxes (thin poles to wide blocks, full-height
or floating); about a third give their own waypoint track (2 to 20 points, which may cross
obstacles). Obstacles that would leave start or goal inside the buffer are dropped, and a
layout the planner cannot solve is drawn again. None of this generator's choices were used to
train the policy or to choose ``ppo``'s decoding, so with a new ``--seed`` it is a set no
solver has seen: the check ``hard_layouts.py`` runs on the tester's files, on files nobody
picked.

Run: ``python benchmarks/random_layouts.py --out DIR [--n 40] [--seed 1]``, then
``python benchmarks/hard_layouts.py --scenarios DIR --methods ga,ppo,ppo+refine``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from uav_spline_env.io import save_scenario
from uav_spline_env.planner import PlanningError, raw_waypoints
from uav_spline_env.world import Box, Cylinder, Scenario


def _point(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, margin: float) -> tuple:
    """A point at least ``margin`` inside the bounds (per axis, capped at a quarter of it)."""
    m = np.minimum(margin, (hi - lo) / 4)
    return tuple(float(v) for v in rng.uniform(lo + m, hi - m))


def _obstacle(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray):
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
    """One scenario of a random kind (see the module docstring)."""
    while True:
        xy = np.exp(rng.uniform(np.log(100.0), np.log(5000.0), 2))
        height = float(np.exp(rng.uniform(np.log(30.0), np.log(600.0))))
        lo, hi = np.zeros(3), np.array([xy[0], xy[1], height])
        if rng.random() < 0.3:  # somewhere else than the origin
            shift = rng.uniform(-5000, 5000, 3) * np.array([1, 1, 0.1])
            lo, hi = lo + shift, hi + shift
        buffer = float(rng.choice([0.0, 2.0, 5.0, 5.0, 10.0, 20.0]))
        margin = 0.05 * float(min(xy))
        start, goal = _point(rng, lo, hi, margin), _point(rng, lo, hi, margin)
        bounds = tuple((float(a), float(b)) for a, b in zip(lo, hi, strict=True))
        ends = np.array([start, goal])
        obstacles = []
        for _ in range(int(rng.integers(0, 41))):
            o = _obstacle(rng, lo, hi)
            probe = Scenario("probe", bounds, start, goal, buffer, (o,))
            if probe.field.distances(ends).min() >= buffer + 1.0:
                obstacles.append(o)
        waypoints = None
        if rng.random() < 0.35:
            inner = [_point(rng, lo, hi, margin) for _ in range(int(rng.integers(0, 19)))]
            waypoints = (start, *inner, goal)
        scenario = Scenario(name, bounds, start, goal, buffer, tuple(obstacles), waypoints)
        if waypoints is not None:
            return scenario
        try:
            raw_waypoints(scenario)
        except PlanningError:  # no path through this layout: draw another
            continue
        return scenario


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="folder to write the files into")
    parser.add_argument("--n", type=int, default=40, help="number of files (default 40)")
    parser.add_argument("--seed", type=int, default=1, help="generator seed (default 1)")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for i in range(args.n):
        scenario = random_layout(f"s{args.seed}-{i:02d}", rng)
        save_scenario(scenario, out / f"{scenario.name}.json")
    print(f"wrote {args.n} scenario files to {out}")


if __name__ == "__main__":
    main()

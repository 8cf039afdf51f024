"""Time the Baseline Polyline planner on paper-like scenarios (one core, cache off).

Usage::

    python benchmarks/planner_time.py [--seeds 1 2 3 4 5] [--repeat 3] [--resolution 20]

Uses :func:`uav_spline_env.scenarios.paper_like` when that module is importable, else an inline
generator of the same kind (2000 x 2000 x 500 m, start ``(0, 0, 20)``, goal
``(2000, 1800, 200)``, 20-30 cylinders and boxes biased toward the start-goal line). Prints
the best-of-``repeat`` wall time per plan and the number of waypoints.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from uav_spline_env.planner import PlannerConfig, plan_path  # noqa: E402
from uav_spline_env.world import Box, Cylinder, Obstacle, Scenario  # noqa: E402

BOUNDS = ((0.0, 2000.0), (0.0, 2000.0), (0.0, 500.0))
START = (0.0, 0.0, 20.0)
GOAL = (2000.0, 1800.0, 200.0)


def inline_paper_like(seed: int) -> Scenario:
    """A paper-like scenario: random towers and buildings near the start-goal line."""
    rng = np.random.default_rng(seed)
    start, goal = np.asarray(START), np.asarray(GOAL)
    direction = (goal - start)[:2] / np.linalg.norm((goal - start)[:2])
    normal = np.array([-direction[1], direction[0]])
    obstacles: list[Obstacle] = []
    n_target = int(rng.integers(20, 31))
    while len(obstacles) < n_target:
        if rng.random() < 0.7:
            t = rng.uniform(0.1, 0.9)
            xy = start[:2] + t * (goal - start)[:2] + rng.uniform(-250, 250) * normal
        else:
            xy = rng.uniform(100, 1900, size=2)
        if rng.random() < 0.4:
            o: Obstacle = Cylinder(
                center=(float(xy[0]), float(xy[1])),
                radius=float(rng.uniform(15, 60)),
                z=(0.0, float(rng.uniform(80, 450))),
            )
        else:
            half = rng.uniform(20, 100, size=2)
            o = Box(
                min=(float(xy[0] - half[0]), float(xy[1] - half[1]), 0.0),
                max=(float(xy[0] + half[0]), float(xy[1] + half[1]), float(rng.uniform(40, 400))),
            )
        probe = Scenario(name="probe", bounds=BOUNDS, start=START, goal=GOAL, obstacles=(o,))
        if probe.signed_distance(np.array([START, GOAL])).min() > 35.0:
            obstacles.append(o)
    return Scenario(
        name=f"inline-paper-like-{seed:02d}",
        bounds=BOUNDS,
        start=START,
        goal=GOAL,
        buffer=5.0,
        obstacles=tuple(obstacles),
    )


def make_scenario(seed: int) -> Scenario:
    """``scenarios.paper_like(seed)`` if available, else :func:`inline_paper_like`."""
    try:
        from uav_spline_env.scenarios import paper_like
    except ImportError:
        return inline_paper_like(seed)
    return paper_like(seed)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--resolution", type=float, default=PlannerConfig().resolution_m)
    args = parser.parse_args()
    config = PlannerConfig(resolution_m=args.resolution, use_cache=False)
    times = []
    for seed in args.seeds:
        scenario = make_scenario(seed)
        best = np.inf
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            path = plan_path(scenario, config)
            best = min(best, time.perf_counter() - t0)
        times.append(best)
        print(
            f"{scenario.name:24s} obstacles={len(scenario.obstacles):3d} "
            f"waypoints={len(path):3d} time={best:.3f} s"
        )
    print(f"mean {np.mean(times):.3f} s, max {np.max(times):.3f} s per plan")


if __name__ == "__main__":
    main()

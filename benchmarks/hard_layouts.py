"""Safety on hard layouts the solvers never saw, checked from the solution files.

Writes 14 scenario files of kinds outside the paper-like bank — wall slaloms with 20-30 m gaps,
walls with windows, a wall to fly over and one to fly under, a grid of boxes, a forest of thin
poles, a small airspace with a descent, a 5 km corridor slalom and an empty airspace — runs
``uav-spline compare`` on them, then re-checks every solution file independently of the
compiled paths that produced it: the curve from scipy's ``BSpline`` at 100,001 parameters,
clearance from the numpy brute-force distances (``ObstacleField``), length and curvature from
those samples, the clearance's minimum and the curvature's maximum zoomed into around the
most extreme samples, and whether it stays inside the airspace. Prints per method the
collision-free and inside-the-airspace counts, the check's disagreements, and for ``ppo``
the median J and time ratios to ``ga``.

``--scenarios DIR`` runs the same on a folder of scenario files instead, e.g. the 38 files an
independent tester wrote (``benchmarks/independent_scenarios/``: other airspace sizes, start
and goal near walls, tiny and huge obstacles, given waypoints, zero and large buffers).

Run: ``python benchmarks/hard_layouts.py [--out runs/hard_layouts] [--methods ...]
[--scenarios DIR]`` (1-2 minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
from scipy.interpolate import BSpline

from training.cli import main as cli
from training.compare import solution_file
from uav_spline_env.io import load_scenario, save_scenario
from uav_spline_env.metrics import TOLERANCE_M
from uav_spline_env.solution import read_solution
from uav_spline_env.world import Box, Cylinder, Scenario

AIRSPACE = ((0.0, 2000.0), (0.0, 2000.0), (0.0, 500.0))
START, GOAL = (0.0, 0.0, 20.0), (2000.0, 1800.0, 200.0)


def _walls(xs, gaps, width=40.0) -> list[Box]:
    """Full-height walls across y at ``xs``, each open only on its ``(y0, y1)`` gap."""
    out = []
    for x, (y0, y1) in zip(xs, gaps, strict=True):
        out += [Box(min=(x, 0.0, 0.0), max=(x + width, y0, 500.0)),
                Box(min=(x, y1, 0.0), max=(x + width, 2000.0, 500.0))]
    return out


def _window(x, y0, y1, z0, z1, width=40.0) -> list[Box]:
    """A full wall with one rectangular window ``[y0, y1] x [z0, z1]``."""
    return [Box(min=(x, 0.0, 0.0), max=(x + width, y0, 500.0)),
            Box(min=(x, y1, 0.0), max=(x + width, 2000.0, 500.0)),
            Box(min=(x, y0, 0.0), max=(x + width, y1, z0)),
            Box(min=(x, y0, z1), max=(x + width, y1, 500.0))]


def _clear_of_ends(obstacles, start, goal, margin=30.0, buffer=5.0):
    ends = np.array([start, goal])
    return tuple(o for o in obstacles
                 if Scenario("probe", AIRSPACE, start, goal, buffer, (o,)).field.distances(ends)
                 .min() >= buffer + margin)


def layouts() -> list[Scenario]:
    """The hard scenarios (deterministic)."""
    rng = np.random.default_rng(2026)

    def default(name, obstacles):
        return Scenario(name, AIRSPACE, START, GOAL, 5.0, _clear_of_ends(obstacles, START, GOAL))

    alt = ((1700.0, 1726.0), (200.0, 226.0))
    grid = [Box(min=(float(x), float(y), 0.0),
                max=(float(x + rng.uniform(110, 130)), float(y + rng.uniform(110, 130)),
                     float(rng.uniform(150, 480))))
            for x in np.arange(100, 1900, 160) for y in np.arange(100, 1900, 160)]
    poles = [Cylinder(center=(float(x), float(y)), radius=9.0, z=(0.0, 500.0))
             for x in np.arange(300, 1800, 40) for y in np.arange(300, 1700, 40)
             if rng.random() < 0.5]
    small = ((0.0, 600.0), (0.0, 400.0), (0.0, 120.0))
    s_start, s_goal = (20.0, 30.0, 100.0), (580.0, 370.0, 15.0)
    small_obs = [Cylinder(center=(float(rng.uniform(60, 540)), float(rng.uniform(40, 360))),
                          radius=float(rng.uniform(8, 25)), z=(0.0, float(rng.uniform(60, 120))))
                 for _ in range(25)]
    corridor = ((0.0, 5000.0), (0.0, 300.0), (0.0, 200.0))
    c_start, c_goal = (10.0, 150.0, 50.0), (4990.0, 150.0, 60.0)
    slalom = [Box(min=(float(x), lo, 0.0), max=(float(x + 60), hi, 200.0))
              for k, x in enumerate(np.arange(300, 4800, 400))
              for lo, hi in [((0.0, 180.0), (120.0, 300.0))[k % 2]]]
    return [
        default("gap-24", _walls([1000.0], [(900.0, 924.0)])),
        default("gap-20x2", _walls([700.0, 1300.0], [(1500.0, 1520.0), (300.0, 320.0)])),
        default("gap-22x3", _walls([500.0, 1000.0, 1500.0],
                                   [(1600.0, 1622.0), (300.0, 322.0), (1600.0, 1622.0)])),
        default("gap-26x4", _walls([400.0, 800.0, 1200.0, 1600.0], alt * 2)),
        default("gap-28x6", _walls([250.0, 550.0, 850.0, 1150.0, 1450.0, 1750.0],
                                   ((1800.0, 1828.0), (100.0, 128.0)) * 3)),
        default("windows-2", _window(700.0, 900.0, 940.0, 300.0, 340.0)
                + _window(1400.0, 300.0, 340.0, 60.0, 100.0)),
        default("over-wall", [Box(min=(1000.0, 0.0, 0.0), max=(1040.0, 2000.0, 470.0))]),
        default("under-bridge", [Box(min=(1000.0, 0.0, 40.0), max=(1060.0, 2000.0, 500.0))]),
        default("box-grid", grid),
        default("pole-forest", poles),
        Scenario("small-descent", small, s_start, s_goal, 3.0,
                 _clear_of_ends(small_obs, s_start, s_goal)),
        Scenario("corridor-slalom", corridor, c_start, c_goal, 5.0,
                 _clear_of_ends(slalom, c_start, c_goal)),
        default("empty", []),
        default("gap-30x5-thick", _walls([300.0, 650.0, 1000.0, 1350.0, 1700.0],
                                         ((100.0, 130.0), (1800.0, 1830.0)) * 2
                                         + ((100.0, 130.0),), width=120.0)),
    ]


def _zoomed(fn, u: np.ndarray, values: np.ndarray, peaks: int = 16, rounds: int = 4) -> float:
    """Largest ``fn`` along ``u``: its ``peaks`` highest sampled local maxima, each zoomed
    into ``rounds`` times on 201 points between its neighbours (a kink or a sub-millimetre
    hook falls between uniform samples). Non-finite values are skipped (the caller checks
    for them)."""
    v = np.where(np.isfinite(values), values, -np.inf)
    pad = np.r_[-np.inf, v, -np.inf]
    local = np.flatnonzero((v >= pad[:-2]) & (v >= pad[2:]) & np.isfinite(v))
    best = float(v.max())
    for i in local[np.argsort(v[local])[-peaks:]]:
        lo, hi = u[max(i - 1, 0)], u[min(i + 1, len(u) - 1)]
        for _ in range(rounds):
            t = np.linspace(lo, hi, 201)
            w = fn(t)
            w = np.where(np.isfinite(w), w, -np.inf)
            j = int(np.argmax(w))
            best = max(best, float(w[j]))
            lo, hi = t[max(j - 1, 0)], t[min(j + 1, len(t) - 1)]
    return best


def check(scenario: Scenario, path: Path) -> list[str]:
    """Disagreements between a solution file's metrics and a recomputation from its curve."""
    sol = read_solution(path)
    m = sol.evaluation.metrics
    curve = BSpline(sol.spline.knots, sol.spline.control_points, sol.spline.degree)
    u = np.linspace(0.0, 1.0, 100_001)
    x = curve(u)
    length = float(np.linalg.norm(np.diff(x, axis=0), axis=1).sum())
    d1 = curve(u, 1)

    def curvature(t: np.ndarray) -> np.ndarray:
        v, a = curve(t, 1), curve(t, 2)
        with np.errstate(divide="ignore", invalid="ignore"):  # a stall: seen as `stops`
            return np.linalg.norm(np.cross(v, a), axis=1) / np.linalg.norm(v, axis=1) ** 3

    def depth(t: np.ndarray) -> np.ndarray:
        return -scenario.field.distances(curve(t)).min(axis=1)

    kappa = curvature(u)
    kappa_max = _zoomed(curvature, u, kappa)
    clearance = -_zoomed(depth, u, depth(u)) if scenario.obstacles else np.inf
    # A stop-and-reverse along a line has C' x C'' = 0: seen instead as the tangent turning
    # by more than 90 degrees from one sample to the next.
    reverses = bool((np.einsum("ij,ij->i", d1[:-1], d1[1:]) < 0.0).any())
    # A sample where the curve stops: its curvature there is unbounded (0/0) as well.
    reverses |= not np.isfinite(kappa).all()
    problems = []
    if abs(m.length_m / length - 1.0) > 1e-3:
        problems.append(f"length {m.length_m:.2f} vs {length:.2f}")
    if reverses:
        # Its curvature is unbounded, so the value depends on the sampling; the metric must
        # report a turn tighter than a 1 m radius.
        if not m.max_curvature_per_m >= 1.0:
            problems.append(f"reverses or stops, but max curvature {m.max_curvature_per_m:.5g}")
    # 2 %, or 1e-6 1/m for a straight curve (rounding noise: a 1000 km radius).
    elif abs(m.max_curvature_per_m - kappa_max) > 0.02 * kappa_max + 1e-6:
        problems.append(f"max curvature {m.max_curvature_per_m:.5g} vs {kappa_max:.5g}")
    if np.isfinite(clearance) and abs(m.min_clearance_m - clearance) > 0.05:
        problems.append(f"min clearance {m.min_clearance_m:.3f} vs {clearance:.3f}")
    if m.collision_free != (clearance >= scenario.buffer - TOLERANCE_M):
        problems.append(f"collision_free {m.collision_free} vs clearance {clearance:.3f}")
    lo, hi = np.asarray(scenario.bounds, dtype=float).T
    excess = float(np.maximum(lo - x, x - hi).max())  # how far outside the airspace, m
    if m.inside_bounds != (excess <= TOLERANCE_M):
        problems.append(f"inside_bounds {m.inside_bounds} vs {excess:.4f} m outside")
    if not (np.allclose(x[0], scenario.start) and np.allclose(x[-1], scenario.goal)):
        problems.append("does not join start to goal")
    return problems


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("runs/hard_layouts"))
    ap.add_argument("--methods", default="ga,ppo,ppo+refine,ga+refine")
    ap.add_argument("--scenarios", type=Path, default=None,
                    help="a folder of scenario files instead of the built-in hard layouts")
    args = ap.parse_args()
    folder = args.scenarios
    if folder is None:
        folder = args.out / "scenarios"
        for s in layouts():
            save_scenario(s, folder / f"{s.name}.json")
    status = cli(["compare", "--scenarios", str(folder), "--methods", args.methods,
                  "--out", str(args.out / "compare"), "--no-figures"])
    if status:
        raise SystemExit(status)
    scenarios = {s.name: s for s in map(load_scenario, sorted(folder.glob("*.json")))}
    methods = set(args.methods.split(","))
    with open(args.out / "compare" / "results.csv", newline="") as fh:
        # compare keeps the rows of an earlier run into the same folder: only this run's.
        rows = [r for r in csv.DictReader(fh)
                if r["scenario"] in scenarios and r["method"] in methods]
    print(f"\nindependent check of {len(rows)} solution files (scipy BSpline, 100,001 "
          "samples, brute-force exact distances)")
    by: dict[str, dict[str, dict]] = {}
    for r in rows:
        by.setdefault(r["method"], {})[r["scenario"]] = r
    for method, runs in by.items():
        bad = 0
        for name in runs:
            issues = check(scenarios[name], solution_file(args.out / "compare", name, method, 0))
            for msg in issues:
                print(f"  {name} / {method}: {msg}")
            bad += bool(issues)
        free = sum(r["collision_free"] == "True" for r in runs.values())
        inside = sum(r["inside_bounds"] == "True" for r in runs.values())
        print(f"{method:12s} collision-free {free}/{len(runs)}, inside the airspace "
              f"{inside}/{len(runs)}, disagreements {bad}")
    if "ppo" in by and "ga" in by:
        names = sorted(set(by["ppo"]) & set(by["ga"]))
        j = [float(by["ppo"][n]["cost_total"]) / float(by["ga"][n]["cost_total"]) for n in names]
        t = [float(by["ga"][n]["compute_time_s"]) / float(by["ppo"][n]["compute_time_s"])
             for n in names]
        print(f"ppo against ga: median J ratio {np.median(j):.2f}, median time ratio "
              f"{np.median(t):.0f}")


if __name__ == "__main__":
    main()

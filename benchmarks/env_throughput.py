"""Steps per second of the Gymnasium envs against a straightforward scipy env step.

Usage::

    python benchmarks/env_throughput.py [--steps 2000] [--repeats 5] [--obstacles 30]

One scenario (``paper_like(1000, n_obstacles=30)``, 14 control points) is pinned, so every
env and the reference step work on the same problem with the same random actions in [-1, 1].
Timings are the minimum over ``--repeats`` runs (the machine is shared and noisy); env and
reference runs are interleaved (every setup, each repeat) so they see the same conditions.

The *straightforward step* is what one would write without the core library: move the knots
as ``UavSpline-v0``'s ``"knots"`` mode does, fit with ``scipy.interpolate.make_lsq_spline``
(unpinned), evaluate the curve and its first two derivatives with ``BSpline``, compute exact
obstacle distances per obstacle in a Python loop, and the terms of J with plain numpy (same
formulas as :mod:`uav_spline_env.cost`; the script checks it agrees with ``problem.cost`` on
the env's own splines).

Rows:

* ``UavSpline-v0`` — ``gymnasium.make`` env (wrappers included), episodes of 50 steps with
  resets; ``info_metrics="final"`` (default: exact dense metrics on the last step) and
  ``"never"``; modes ``knots`` and ``control_points``.
* ``UavSplinePlace-v0`` — one-step episodes, reset included.
* ``vector N`` — :class:`~uav_spline_env.envs.vector.UavSplineVectorEnv`, env steps/s.
* ``reset`` — one reset from a warm bank of 8 scenarios (target <= 5 ms).
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
from scipy.interpolate import make_lsq_spline

import uav_spline_env  # noqa: F401 - registers the envs

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cost_eval import straightforward_cost

from uav_spline_env.envs.scenario_source import prepare
from uav_spline_env.metrics import compute_metrics
from uav_spline_env.problem import Problem
from uav_spline_env.scenarios import paper_like


class StraightforwardStep:
    """A plain env step: scipy ``make_lsq_spline`` fit + ``straightforward_cost`` (BSpline
    evaluation, a Python loop over the obstacles, the term formulas written plainly)."""

    def __init__(self, problem: Problem, knots: np.ndarray) -> None:
        self.problem = problem
        self.t0 = knots.copy()
        self.t = knots.copy()
        self.min_gap = problem.min_gap
        self.j0 = self.cost(*self.fit(self.t))

    def reset(self) -> None:
        self.t = self.t0.copy()

    def fit(self, interior: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        full = np.r_[np.zeros(4), interior, np.ones(4)]
        spl = make_lsq_spline(self.problem.params, self.problem.waypoints, full, k=3)
        return full, spl.c

    def cost(self, full: np.ndarray, c: np.ndarray) -> float:
        return straightforward_cost(self.problem, full, c)

    def step(self, action: np.ndarray, frac: float = 0.5) -> float:
        a = np.clip(np.asarray(action, dtype=float), -1, 1)
        gap = np.diff(np.r_[0.0, self.t, 1.0])
        t = np.sort(self.t + a * frac * np.where(a > 0, gap[1:], gap[:-1]))
        q = len(t)
        offs = self.min_gap * np.arange(1, q + 1)  # minimum spacing, plainly
        self.t = np.clip(np.maximum.accumulate(t - offs), 0, 1 - (q + 1) * self.min_gap) + offs
        j = self.cost(*self.fit(self.t))
        return -j / self.j0


def _best(fn, repeats: int) -> float:
    return min(fn() for _ in range(repeats))


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def rollout_time(env: gym.Env, actions: np.ndarray) -> float:
    env.reset(seed=0)
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return time.perf_counter() - t0


def reference_time(ref: StraightforwardStep, actions: np.ndarray, horizon: int = 50) -> float:
    ref.reset()
    t0 = time.perf_counter()
    for i, a in enumerate(actions):
        ref.step(a)
        if (i + 1) % horizon == 0:
            ref.reset()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--obstacles", type=int, default=30)
    ap.add_argument("--vector", type=str, default="16,64", help="vector env sizes")
    args = ap.parse_args()
    warnings.simplefilter("ignore")  # the passive checker's notes are not the point here

    sc = paper_like(1000, n_obstacles=args.obstacles)
    entry = prepare(sc)
    p = entry.problem
    print(
        f"scenario {sc.name}: {len(sc.obstacles)} obstacles, {len(p.waypoints)} waypoints, "
        f"{p.n_control} control points, J0={entry.j0:.4g}"
    )
    rng = np.random.default_rng(0)
    q = p.n_interior
    acts = rng.uniform(-1, 1, (args.steps, q)).astype(np.float32)

    ref = StraightforwardStep(p, entry.chord_knots)
    # Check the reference cost on the env's own (pinned) splines.
    env = gym.make("uav_spline_env:UavSpline-v0", scenarios=[sc], info_metrics="never")
    env.reset(seed=0)
    rel = 0.0
    for a in acts[:20]:
        _, _, _, _, info = env.step(a)
        s = env.unwrapped.current_spline()
        rel = max(rel, abs(ref.cost(s.knots, s.control_points) - info["J"]) / info["J"])
    print(f"reference J vs problem.cost on 20 env splines: max rel diff {rel:.2e}")

    ref_s = []
    env_specs = {
        "UavSpline-v0 knots (info_metrics=final)": dict(info_metrics="final"),
        "UavSpline-v0 knots (info_metrics=never)": dict(info_metrics="never"),
        "UavSpline-v0 control_points (never)": dict(
            info_metrics="never", action_mode="control_points"
        ),
    }
    envs = {
        k: gym.make("uav_spline_env:UavSpline-v0", scenarios=[sc], **kw)
        for k, kw in env_specs.items()
    }
    cp_acts = rng.uniform(-1, 1, (args.steps, 3 * (p.n_control - 2))).astype(np.float32)
    # Every measured setup: (seconds for one run, env steps in it).
    runners: dict[str, tuple] = {
        k: (lambda e=e, a=(cp_acts if "control_points" in k else acts): rollout_time(e, a),
            args.steps)
        for k, e in envs.items()
    }
    place_acts = rng.uniform(-1, 1, (args.steps, q + 1)).astype(np.float32)
    for kw in ("final", "never"):
        e = gym.make("uav_spline_env:UavSplinePlace-v0", scenarios=[sc], info_metrics=kw)
        n = args.steps if kw == "never" else max(args.steps // 20, 20)
        runners[f"UavSplinePlace-v0 (info_metrics={kw}, reset incl.)"] = (
            lambda e=e, n=n: rollout_time(e, place_acts[:n]), n)

    from uav_spline_env.envs.vector import UavSplineVectorEnv

    for N in (int(v) for v in args.vector.split(",") if v):
        venv = UavSplineVectorEnv(N, scenarios=[sc], max_episode_steps=50)
        va = rng.uniform(-1, 1, (50, N, q)).astype(np.float32)

        def vec_run(venv=venv, va=va) -> float:
            venv.reset(seed=0)
            t0 = time.perf_counter()
            for a in va:
                venv.step(a)
            return time.perf_counter() - t0

        runners[f"vector UavSpline-v0 N={N} (knots)"] = (vec_run, 50 * N)

    times: dict[str, list[float]] = {k: [] for k in runners}
    for _ in range(args.repeats):  # interleaved, so every setup sees the reference's load
        ref_s.append(reference_time(ref, acts))
        for k, (run, _) in runners.items():
            times[k].append(run())
    ref_rate = args.steps / min(ref_s)
    rows = [(k, n / min(times[k])) for k, (_, n) in runners.items()]

    bank = gym.make("uav_spline_env:UavSpline-v0", bank_size=8).unwrapped
    for i in range(8):
        bank.reset(options={"index": i})  # warm: plan + prepare every scenario once

    def resets() -> float:
        t0 = time.perf_counter()
        for i in range(200):
            bank.reset(seed=i)
        return (time.perf_counter() - t0) / 200

    reset_ms = 1e3 * _best(resets, args.repeats)

    # Where a UavSpline-v0 "knots" step goes: the core calls on the splines the rollout visits.
    one = envs["UavSpline-v0 knots (info_metrics=never)"].unwrapped
    one.reset(seed=0)
    visited = []
    for a in acts[:200]:
        *_, truncated, _ = one.step(a)
        visited.append(one.current_spline())
        if truncated:  # the horizon: a step past it is refused
            one.reset()
    interior = [s.interior_knots.copy() for s in visited]

    def per_call(fn) -> float:
        def run() -> float:
            t0 = time.perf_counter()
            for k, s in zip(interior, visited, strict=True):
                fn(k, s)
            return time.perf_counter() - t0

        return 1e6 * _best(run, args.repeats) / len(visited)

    sampled = p.cost(visited[0].knots, visited[0].control_points, samples=True)
    parts = {
        "problem.repair": per_call(lambda k, s: p.repair(k)),
        "problem.fit": per_call(lambda k, s: p.fit(k)),
        "problem.cost (with samples)": per_call(
            lambda k, s: p.cost(s.knots, s.control_points, samples=True)
        ),
        "observation spline features": per_call(lambda k, s: entry.featurizer(sampled)),
    }
    limits = p.cost_config.limits
    t_eval = _best(
        lambda: _timed(lambda: compute_metrics(p.scenario, visited[-1], limits)), args.repeats
    )

    print()
    print(f"{'what':58s} {'steps/s':>10s} {'x ref':>7s}")
    print(f"{'straightforward scipy step (reference)':58s} {ref_rate:10.0f} {1.0:7.2f}")
    for name, rate in rows:
        print(f"{name:58s} {rate:10.0f} {rate / ref_rate:7.2f}")
    print(f"\nreset from a warm bank: {reset_ms:.3f} ms (target <= 5 ms)")
    print("UavSpline-v0 knots step, isolated parts (us per call):")
    for name, us in parts.items():
        print(f"  {name:32s} {us:8.1f}")
    print(f"  {'compute_metrics (final step only)':32s} {1e6 * t_eval:8.1f}")
    headline = dict(rows)["UavSpline-v0 knots (info_metrics=final)"]
    print(
        f"UavSpline-v0 (default kwargs) / straightforward: {headline / ref_rate:.2f}x "
        f"(the env issue asked >= 4x, aiming for >= 8x and >= 5000 steps/s; load lowers it)"
    )


if __name__ == "__main__":
    main()

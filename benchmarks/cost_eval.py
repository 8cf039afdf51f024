"""Time one evaluation of J against a straightforward scipy implementation, in the same run.

Setting of the issue: 14 control points, 40 waypoints, 30 obstacles, 256 samples. Prints the
time per evaluation of

* ``straightforward`` - ``scipy.interpolate.BSpline`` for C, C', C'' plus a Python loop over
  the obstacles and the term formulas written plainly (it returns the same J: checked);
* ``single``          - ``Problem.cost`` on one spline;
* ``batched``         - ``Problem.cost`` on 64 splines in one call, per spline (a GA population);
* ``fit+cost``        - ``Problem.cost_of_knots`` on 64 knot vectors, per spline (the GA fitness).

Times are the minimum over repeats (the machine is noisy); ratios are what to compare.

Run: ``python benchmarks/cost_eval.py``
"""

from __future__ import annotations

import timeit

import numpy as np
from scipy.interpolate import BSpline

from uav_spline_env.config import SplineConfig
from uav_spline_env.problem import Problem
from uav_spline_env.scenarios import paper_like
from uav_spline_env.world import Cylinder


def _problem() -> Problem:
    sc = paper_like(7, n_obstacles=30)
    raw = Problem.from_scenario(sc).waypoints
    # Resample the raw track to exactly 40 waypoints along its length.
    s = np.r_[0, np.cumsum(np.linalg.norm(np.diff(raw, axis=0), axis=1))]
    t = np.linspace(0, s[-1], 40)
    wp = np.stack([np.interp(t, s, raw[:, i]) for i in range(3)], axis=1)
    return Problem(sc, wp, SplineConfig(n_control=14))


def straightforward_cost(pb: Problem, knots: np.ndarray, c: np.ndarray) -> float:
    """J computed the plain way: scipy evaluation, one obstacle at a time."""
    cfg, lim, w = pb.cost_config, pb.cost_config.limits, pb.cost_config.weights
    spl = BSpline(knots, c, 3)
    u, ws = pb.sample_params, pb.sample_weights
    X, V, A = spl(u), spl(u, 1), spl(u, 2)
    d = np.full(len(u), np.inf)
    for o in pb.scenario.obstacles:
        if isinstance(o, Cylinder):
            dr = np.hypot(X[:, 0] - o.center[0], X[:, 1] - o.center[1]) - o.radius
            zc, hz = (o.z[0] + o.z[1]) / 2, (o.z[1] - o.z[0]) / 2
            dz = np.abs(X[:, 2] - zc) - hz
            di = np.hypot(np.maximum(dr, 0), np.maximum(dz, 0)) + np.minimum(np.maximum(dr, dz), 0)
        else:
            lo, hi = np.array(o.min), np.array(o.max)
            q = np.abs(X - (lo + hi) / 2) - (hi - lo) / 2
            di = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
        d = np.minimum(d, di)
    sp = np.linalg.norm(V, axis=1)
    ds = ws * sp
    L = ds.sum()
    kappa = np.linalg.norm(np.cross(V, A), axis=1) / sp**3
    T = L / lim.v_cruise_mps
    vel, acc = sp / T, np.linalg.norm(A, axis=1) / T**2
    dev = spl(pb.params) - pb.waypoints
    data = (dev**2).sum(axis=1).mean() / cfg.data_scale_m**2
    curvature = (kappa**2 * ds).sum() / (cfg.curvature_scale_per_m**2 * pb.raw_length_m)
    viol = (
        np.maximum(vel / lim.v_max_mps - 1, 0) ** 2
        + np.maximum(acc / lim.a_max_mps2 - 1, 0) ** 2
        + np.maximum(kappa / lim.kappa_max_per_m - 1, 0) ** 2
        + np.maximum(1 - vel / lim.v_min_mps, 0) ** 2
    )
    dynamics = (viol * ds).sum() / L
    length = L / pb.raw_length_m
    h = np.diff(knots[3:-3])
    knots_term = np.mean(np.log(h / h.mean()) ** 2)
    m, b = cfg.clearance_margin_m, pb.scenario.buffer
    x = np.maximum(b + m - d, 0) / m
    lo, hi = pb.scenario.bounds_array.T
    y = np.maximum(-np.minimum(X - lo, hi - X).min(axis=1), 0) / cfg.airspace_scale_m
    obstacle = ((x**2 + x**4 + y**2 + y**4) * ds).sum() / m
    return float(
        w.data * data
        + w.curvature * curvature
        + w.dynamics * dynamics
        + w.length * length
        + w.knots * knots_term
        + w.obstacle * obstacle
    )


def _best(fn, number: int, repeat: int = 7) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number


def main() -> None:
    pb = _problem()
    rng = np.random.default_rng(0)
    P = 64
    interior = pb.repair(pb.chord_knots() + rng.normal(0, 0.01, (P, pb.n_interior)))
    knots = pb.full_knots(interior)
    c = pb.fit(interior)
    ours = pb.cost(knots[0], c[0]).total[0]
    plain = straightforward_cost(pb, knots[0], c[0])
    assert abs(ours - plain) <= 1e-8 * abs(plain), (ours, plain)
    # Also a spline that nearly stalls at its start and bends hard, so that the dynamics
    # hinges (v_min, kappa_max) are active too.
    odd = c[0].copy()
    odd[1] = odd[0] + 0.01 * (odd[1] - odd[0])
    odd[6] += [0.0, 150.0, 80.0]
    res = pb.cost(knots[0], odd)
    assert res.terms["dynamics"][0] > 0
    odd_plain = straightforward_cost(pb, knots[0], odd)
    assert abs(res.total[0] - odd_plain) <= 1e-8 * abs(odd_plain), (res.total[0], odd_plain)

    t_plain = _best(lambda: straightforward_cost(pb, knots[0], c[0]), 200)
    t_single = _best(lambda: pb.cost(knots[0], c[0]), 200)
    t_batch = _best(lambda: pb.cost(knots, c), 10) / P
    t_fit_batch = _best(lambda: pb.cost_of_knots(interior), 10) / P
    print(
        f"setting: {pb.n_control} control points, {len(pb.waypoints)} waypoints, "
        f"{len(pb.scenario.obstacles)} obstacles, {len(pb.sample_params)} samples"
    )
    print(f"J (ours) = {ours:.6f}, J (straightforward) = {plain:.6f}")
    print(f"straightforward scipy   {t_plain * 1e6:8.1f} us / evaluation")
    print(
        f"single call             {t_single * 1e6:8.1f} us / evaluation   "
        f"x{t_plain / t_single:.1f} faster"
    )
    print(
        f"batched (P={P})          {t_batch * 1e6:8.1f} us / evaluation   "
        f"x{t_plain / t_batch:.1f} faster"
    )
    print(f"batched fit + cost      {t_fit_batch * 1e6:8.1f} us / evaluation")


if __name__ == "__main__":
    main()

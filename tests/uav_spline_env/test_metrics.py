"""Metrics agree with an independent recomputation from the spline alone."""

import numpy as np
import pytest
from scipy.interpolate import BSpline

from uav_spline_env.bspline import Spline, clamp
from uav_spline_env.config import UavLimits
from uav_spline_env.evaluation import evaluate
from uav_spline_env.metrics import (
    METRIC_SAMPLES,
    TOLERANCE_M,
    _reversal_curvature,
    compute_metrics,
)
from uav_spline_env.world import Box, Scenario


def _independent(scenario, spline, n=50_001):
    bs = BSpline(spline.knots, spline.control_points, spline.degree)
    u = np.linspace(0, 1, n)
    X = bs(u)
    L = np.linalg.norm(np.diff(X, axis=0), axis=1).sum()
    d = scenario.signed_distance(X).min()
    if spline.degree >= 2:
        V, A = bs(u, 1), bs(u, 2)
        kappa = (np.linalg.norm(np.cross(V, A), axis=1) / np.linalg.norm(V, axis=1) ** 3).max()
    else:
        kappa = None
    direct = np.linalg.norm(np.subtract(scenario.goal, scenario.start))
    return L, L / direct, kappa, d


@pytest.mark.parametrize("fixture", ["paper_problem", "wall_problem"])
def test_metrics_match_independent_recomputation(fixture, request):
    pb = request.getfixturevalue(fixture)
    for spline in (pb.spline_from_knots(pb.chord_knots()), pb.polyline()):
        m = compute_metrics(pb.scenario, spline, pb.cost_config.limits)
        L, sr, kappa, d = _independent(pb.scenario, spline)
        assert m.length_m == pytest.approx(L, rel=1e-4)
        assert m.straightness_ratio == pytest.approx(sr, rel=1e-4)
        assert abs(m.min_clearance_m - d) < 0.05
        assert m.min_clearance_m <= d + 1e-9  # refined minimum is never above the sampled one
        assert m.collision_free == (m.min_clearance_m >= pb.scenario.buffer - TOLERANCE_M)
        if kappa is not None:
            assert m.max_curvature_per_m == pytest.approx(kappa, rel=0.01)


def test_polyline_is_collision_free_and_exact(paper_problem):
    pb = paper_problem
    ev = evaluate(pb, pb.polyline())
    assert ev.metrics.collision_free
    assert ev.metrics.length_m == pytest.approx(pb.raw_length_m, rel=1e-9)
    assert ev.metrics.inside_bounds


def test_sampling_density_is_converged(paper_problem):
    import uav_spline_env.metrics as metrics

    pb = paper_problem
    spline = pb.spline_from_knots(pb.chord_knots())
    base = compute_metrics(pb.scenario, spline, pb.cost_config.limits)
    old = metrics.METRIC_SAMPLES
    try:
        metrics.METRIC_SAMPLES = 4 * METRIC_SAMPLES
        fine = compute_metrics(pb.scenario, spline, pb.cost_config.limits)
    finally:
        metrics.METRIC_SAMPLES = old
    assert base.max_curvature_per_m == pytest.approx(fine.max_curvature_per_m, rel=0.01)
    assert base.length_m == pytest.approx(fine.length_m, rel=1e-6)


def test_collision_with_an_obstacle_outside_the_airspace_is_reported():
    # A curve that leaves the airspace and runs through a tower standing outside it.
    from uav_spline_env.bspline import Spline, clamp
    from uav_spline_env.config import UavLimits
    from uav_spline_env.world import Cylinder, Scenario

    scenario = Scenario(
        "outside", ((0, 500), (0, 500), (0, 500)), (10, 10, 50), (400, 400, 50), 5.0,
        (Cylinder((-60.0, 250.0), 10.0, (0.0, 100.0)),),
    )
    cp = np.array([[10, 10, 50], [-60, 150, 50], [-60, 262, 50], [-60, 262, 50],
                   [-60, 350, 50], [100, 140, 50], [210, 140, 50], [400, 400, 50]], float)
    spline = Spline(clamp(np.linspace(0, 1, 6)[1:-1]), cp, 3)
    m = compute_metrics(scenario, spline, UavLimits())
    exact = scenario.signed_distance(spline(np.linspace(0, 1, 20001))).min()
    assert not m.collision_free and not m.inside_bounds
    assert m.min_clearance_m == pytest.approx(exact, abs=1e-2)


def test_a_dip_between_samples_is_found_behind_many_closer_samples():
    # A 28 km straight track past nine thin towers: eight at 5.2 m sit on metric samples,
    # the ninth at 4.5 m (inside the 5 m buffer) halfway between two samples, where its
    # sampled clearance (5.5 m) is not among the lowest few. It must still be found.
    from uav_spline_env.bspline import Spline
    from uav_spline_env.config import UavLimits
    from uav_spline_env.world import Cylinder, Scenario

    length, h = 28_000.0, 28_000.0 / (METRIC_SAMPLES - 1)
    towers = [Cylinder((round((1000 + 3000 * k) / h) * h, 106.2), 1.0, (0.0, 100.0))
              for k in range(8)]
    towers.append(Cylinder(((round(26050 / h) + 0.5) * h, 105.5), 1.0, (0.0, 100.0)))
    scenario = Scenario("towers", ((0, length), (0, 200), (0, 100)), (0, 100, 50),
                        (length, 100, 50), 5.0, tuple(towers))
    # Degree 1, two control points: uniform in arc length, so the samples fall where planned.
    line = Spline(np.array([0.0, 0.0, 1.0, 1.0]), np.array([[0, 100, 50], [length, 100, 50]]), 1)
    m = compute_metrics(scenario, line, UavLimits())
    assert m.min_clearance_m == pytest.approx(4.5, abs=1e-6)
    assert not m.collision_free


@pytest.mark.parametrize("off_line_m", [0.0, 1e-3])
def test_a_stop_and_reverse_on_a_straight_line_is_a_cusp(off_line_m):
    # Collinear control points out to x = 800 and back: the curve stops and reverses, where
    # C' x C'' = 0 (exactly so on the line), yet the cusp must show as a huge curvature.
    sc = Scenario("reverse", ((0, 1000), (0, 400), (0, 100)), (0, 200, 50), (1000, 200, 50))
    x = np.array([0.0, 300.0, 600.0, 800.0, 800.0, 500.0, 200.0, 200.0, 600.0, 1000.0])
    c = np.column_stack([x, np.full_like(x, 200.0), np.full_like(x, 50.0)])
    c[4:6, 1] += off_line_m
    spline = Spline(clamp(np.linspace(0, 1, len(x) - 2)[1:-1]), c, 3)
    vx = BSpline(spline.knots, c, 3)(np.linspace(0, 1, 20_001), 1)[:, 0]
    assert (np.diff(np.sign(vx[np.abs(vx) > 0])) != 0).sum() == 2  # two reversals
    m = compute_metrics(sc, spline, UavLimits())
    assert m.max_curvature_per_m > 100.0


def test_a_smooth_curve_has_no_reversal_curvature(paper_problem):
    spline = paper_problem.spline_from_knots(paper_problem.chord_knots())
    u = np.union1d(np.linspace(0, 1, METRIC_SAMPLES), spline.knots)
    X, V = (BSpline(spline.knots, spline.control_points, 3)(u, nu) for nu in (0, 1))
    assert _reversal_curvature(X, V, np.linalg.norm(V, axis=1)) == 0.0


def test_a_curvature_spike_inside_a_very_short_knot_span_is_found():
    # A first knot span of 7.5e-5 (a third of the uniform samples' spacing) whose curvature
    # peaks about 1e-6 from its end: a dense check finds it, so must the metrics.
    open_air = Scenario("open", ((-1e4, 1e4), (-1e4, 1e4), (-1e4, 1e4)), (0, 0, 0),
                        (100, 0, 0), 5.0, ())
    interior = np.r_[7.5e-5, np.linspace(0.05, 0.95, 21)]
    u = np.union1d(np.linspace(0, 1, 200_001), np.linspace(0, 2e-4, 20_001))
    for seed in (1, 2, 9, 14, 17):
        c = np.cumsum(np.random.default_rng(seed).normal(0, 50, (26, 3)), axis=0)
        spline = Spline(clamp(interior), c, 3)
        bs = BSpline(spline.knots, c, 3)
        V, A = bs(u, 1), bs(u, 2)
        dense = np.max(np.linalg.norm(np.cross(V, A), axis=1) / np.linalg.norm(V, axis=1) ** 3)
        got = compute_metrics(open_air, spline, UavLimits()).max_curvature_per_m
        assert got == pytest.approx(dense, rel=1e-2), seed


@pytest.mark.parametrize(("gap", "safe"), [(0.0, True), (-4e-14, True), (-1e-6, False)])
def test_collision_free_at_the_buffer_allows_round_off_only(gap, safe):
    # A curve from a start on the buffer: its evaluation there is off by ~1e-14 m either way
    # (a start placed exactly on a box face came out 4e-14 m inside), which must not decide.
    roof = Box(min=(400.0, 400.0, 0.0), max=(600.0, 600.0, 300.0))
    start = np.array([500.0, 500.0, 305.0 + gap])
    goal = np.array([1500.0, 1500.0, 450.0])
    scenario = Scenario(name="t", bounds=((0.0, 2000.0), (0.0, 2000.0), (0.0, 500.0)),
                        start=tuple(start), goal=tuple(goal), buffer=5.0, obstacles=(roof,))
    c = start + np.linspace(0.0, 1.0, 6)[:, None] * (goal - start)
    c[1] = start + (5.0, 5.0, 10.0)  # leaves the roof upwards
    m = compute_metrics(scenario, Spline(clamp(np.linspace(0, 1, 4)[1:-1]), c, 3), UavLimits())
    assert m.min_clearance_m == pytest.approx(5.0 + gap, abs=1e-12)
    assert m.collision_free is safe


def test_a_curvature_peak_beside_a_near_duplicate_sample_is_found():
    # A ga+refine curve from a probe: the middle of the span around u = 0.5 lands 6e-17 from
    # the uniform sample 0.5, and the peak just beyond that pair was missed (0.030377 1/m
    # reported against 0.031802). A near-stall there (control points 6 and 7 out of order).
    knots = np.r_[[0.0] * 4, [0.08280033997658841, 0.16560067995317684, 0.25245539539601647,
                              0.3514732372376099, 0.45049107907920327, 0.5495089209207966,
                              0.6485267627623902, 0.7475446046039835, 0.8343993200468233,
                              0.9171996600234116], [1.0] * 4]
    c = np.array([
        [0.0, 100.0, 40.0], [0.6629970924923692, 98.18420448106006, 40.000003975236226],
        [14.990297328747113, 58.77389806413478, 39.99507220153676],
        [63.13246863096684, 0.0, 39.99991970350128], [107.29321861626966, 0.0, 39.99999585453395],
        [139.64132809218646, 0.0, 40.00003225496087], [272.0650267260417, 0.0, 40.00001388291909],
        [227.9120249985238, 0.0, 40.00002433778486],
        [360.57256307167484, 2.7755575615628914e-17, 39.999980556696364],
        [394.1057432500102, 0.0, 40.000017117778945], [437.3045245988712, 0.0, 39.99982923796414],
        [484.8768220000848, 58.7930162907711, 39.986023487717596],
        [499.35104769572473, 98.23969956231544, 39.99989978182599], [500.0, 100.0, 40.0]])
    scenario = Scenario(name="strip", bounds=((0.0, 500.0), (0.0, 100.0), (0.0, 80.0)),
                        start=tuple(c[0]), goal=tuple(c[-1]), buffer=5.0, obstacles=())
    m = compute_metrics(scenario, Spline(knots, c, 3), UavLimits())
    bs = BSpline(knots, c, 3)
    u = np.linspace(0.4995, 0.5005, 200_001)
    V, A = bs(u, 1), bs(u, 2)
    peak = (np.linalg.norm(np.cross(V, A), axis=1) / np.linalg.norm(V, axis=1) ** 3).max()
    assert peak == pytest.approx(0.0318019, rel=1e-5)
    assert m.max_curvature_per_m == pytest.approx(peak, rel=1e-6)

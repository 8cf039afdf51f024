"""The one evaluator: J's terms recomputed from their definitions with scipy, and the metrics."""

import dataclasses

import numpy as np
import pytest
from scipy.interpolate import BSpline

from uav_spline_env import evaluation
from uav_spline_env.bspline import Spline, clamp
from uav_spline_env.config import CostConfig, UavLimits
from uav_spline_env.cost import TERMS, menger_curvature
from uav_spline_env.evaluation import Evaluation, evaluate, warm_up
from uav_spline_env.metrics import compute_metrics
from uav_spline_env.problem import Problem
from uav_spline_env.world import Box, Cylinder, Scenario


def _line(a, b, n=30):
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) * np.asarray(a, float) + t * np.asarray(b, float)


def _terms_by_definition(pb: Problem, spline: Spline, n: int = 40_001) -> dict[str, float]:
    """J's terms as the cost module documents them, on a dense grid (trapezoidal rule)."""
    bs = BSpline(spline.knots, spline.control_points, spline.degree)
    cfg, lim = pb.cost_config, pb.cost_config.limits
    u = np.linspace(0.0, 1.0, n)
    X, V, A = bs(u), bs(u, 1), bs(u, 2)
    speed = np.linalg.norm(V, axis=1)
    L = np.trapezoid(speed, u)
    kappa = np.linalg.norm(np.cross(V, A), axis=1) / speed**3
    T = L / lim.v_cruise_mps
    v, a = speed / T, np.linalg.norm(A, axis=1) / T**2

    def relu(x):
        return np.maximum(x, 0.0)

    excess = (relu(v / lim.v_max_mps - 1) ** 2 + relu(a / lim.a_max_mps2 - 1) ** 2
              + relu(kappa / lim.kappa_max_per_m - 1) ** 2 + relu(1 - v / lim.v_min_mps) ** 2)
    m = cfg.clearance_margin_m
    x = relu(pb.scenario.buffer + m - pb.scenario.signed_distance(X)) / m
    y = relu(-pb.scenario.bounds_distance(X)) / cfg.airspace_scale_m
    k, t = spline.degree, spline.knots
    spans = np.diff(t[k : len(t) - k])
    return {
        "data": np.mean(np.sum((bs(pb.params) - pb.waypoints) ** 2, axis=1)) / cfg.data_scale_m**2,
        "curvature": np.trapezoid(kappa**2 * speed, u)
        / (cfg.curvature_scale_per_m**2 * pb.raw_length_m),
        "dynamics": np.trapezoid(excess * speed, u) / L,
        "length": L / pb.raw_length_m,
        "knots": np.mean(np.log(spans / spans.mean()) ** 2),
        "obstacle": np.trapezoid((x**2 + x**4 + y**2 + y**4) * speed, u) / m,
    }


@pytest.fixture(scope="module")
def wiggle() -> tuple[Problem, Spline]:
    """A weaving curve past a tower (inside its margin band, outside its buffer), flown with
    limits it breaks, on non-uniform knots: every term of J is non-zero."""
    sc = Scenario("wiggle", ((0, 1000), (0, 400), (0, 200)), (0, 200, 50), (1000, 200, 50), 5.0,
                  (Cylinder((500.0, 231.0), 20.0, (0.0, 150.0)),))
    n = 12
    x = 1000 * (1 - np.cos(np.pi * np.arange(n) / (n - 1))) / 2
    y = 200 + np.r_[0, 30 * (-1.0) ** np.arange(n - 2), 0]
    cp = np.column_stack([x, y, np.full(n, 50.0)])
    interior = np.array([0.1, 0.2, 0.3, 0.45, 0.55, 0.7, 0.8, 0.9])
    limits = UavLimits(v_cruise_mps=8.0, kappa_max_per_m=0.03, v_max_mps=12.0)
    pb = Problem(sc, _line(sc.start, sc.goal), cost_config=CostConfig(limits=limits))
    return pb, Spline(clamp(interior), cp, 3)


def test_every_term_matches_its_definition(wiggle):
    pb, spline = wiggle
    ev = evaluate(pb, spline)
    assert isinstance(ev, Evaluation) and list(ev.terms) == list(TERMS)
    expected = _terms_by_definition(pb, spline)
    assert all(expected[t] > 0 for t in TERMS)
    for t in TERMS:
        assert ev.terms[t] == pytest.approx(expected[t], rel=5e-3), t
    assert ev.total == pytest.approx(sum(pb.weight_vector[i] * expected[t]
                                         for i, t in enumerate(TERMS)), rel=5e-3)
    assert ev.metrics.collision_free and ev.collision_free


@pytest.mark.parametrize("fixture", ["paper_problem", "wall_problem"])
def test_fitted_curves_match_the_definitions(fixture, request):
    pb: Problem = request.getfixturevalue(fixture)
    spline = pb.spline_from_knots(pb.chord_knots())
    ev = evaluate(pb, spline)
    expected = _terms_by_definition(pb, spline)
    for t in ("data", "knots"):
        assert ev.terms[t] == pytest.approx(expected[t], rel=1e-9), t
    assert ev.terms["length"] == pytest.approx(expected["length"], rel=1e-3)
    assert ev.terms["curvature"] == pytest.approx(expected["curvature"], rel=1e-2)
    w = dict(zip(TERMS, pb.weight_vector, strict=True))
    assert ev.total == pytest.approx(sum(w[t] * ev.terms[t] for t in TERMS), rel=1e-12)
    assert ev.metrics == compute_metrics(pb.scenario, spline, pb.cost_config.limits)
    assert ev.collision_free == ev.metrics.collision_free


def test_flight_metrics_use_the_cruise_timing(wiggle):
    pb, spline = wiggle
    m = evaluate(pb, spline).metrics
    bs = spline.to_scipy()
    u = np.linspace(0, 1, 40_001)
    L = np.linalg.norm(np.diff(bs(u), axis=0), axis=1).sum()
    T = L / pb.cost_config.limits.v_cruise_mps
    assert m.length_m == pytest.approx(L, rel=1e-6)
    assert m.max_speed_mps == pytest.approx(np.linalg.norm(bs(u, 1), axis=1).max() / T, rel=1e-4)
    assert m.max_accel_mps2 == pytest.approx(np.linalg.norm(bs(u, 2), axis=1).max() / T**2,
                                             rel=1e-4)
    assert m.straightness_ratio == pytest.approx(L / 1000.0, rel=1e-6)


def test_a_spline_with_more_control_points_gets_its_own_samples(paper_problem):
    pb = paper_problem
    wide = pb.with_n_control(32)
    assert pb.with_n_control(pb.n_control) is pb
    assert len(pb.sample_params) == 256 and len(wide.sample_params) == 16 * 29
    spline = wide.spline_from_knots(wide.chord_knots())
    ev = evaluate(pb, spline)
    assert ev == evaluate(wide, spline)
    assert ev.total != pytest.approx(
        float(pb.cost(spline.knots, spline.control_points).total[0]), rel=1e-9)


def test_a_straight_curve_in_open_air_costs_only_its_data_and_length():
    sc = Scenario("open", ((0, 1000), (0, 1000), (0, 300)), (0, 500, 100), (1000, 500, 100))
    pb = Problem(sc, _line(sc.start, sc.goal))
    spline = pb.spline_from_knots(pb.uniform_knots())
    ev = evaluate(pb, spline)
    assert ev.terms["data"] == pytest.approx(0.0, abs=1e-10)
    assert ev.terms["length"] == pytest.approx(1.0, rel=1e-9)
    for t in ("curvature", "knots", "obstacle"):
        assert ev.terms[t] == pytest.approx(0.0, abs=1e-12), t
    assert ev.metrics.min_clearance_m == np.inf and ev.collision_free
    assert ev.metrics.straightness_ratio == pytest.approx(1.0, rel=1e-9)
    assert ev.metrics.max_curvature_per_m == pytest.approx(0.0, abs=1e-9)


def test_a_curve_through_a_building_is_a_collision():
    # Straight through the centre of a 100 m cube: 50 m deep at the deepest point.
    sc = Scenario("through", ((0, 1000), (0, 1000), (0, 300)), (0, 500, 100), (1000, 500, 100),
                  5.0, (Box((450.0, 450.0, 50.0), (550.0, 550.0, 150.0)),))
    pb = Problem(sc, _line(sc.start, sc.goal))
    ev = evaluate(pb, pb.spline_from_knots(pb.uniform_knots()))
    assert not ev.collision_free and not ev.metrics.collision_free
    assert ev.metrics.min_clearance_m == pytest.approx(-50.0, abs=1e-3)
    assert ev.terms["obstacle"] > 1e3
    clear = Problem(dataclasses.replace(sc, obstacles=()), pb.waypoints)
    spline = pb.spline_from_knots(pb.uniform_knots())
    assert ev.total - evaluate(clear, spline).total == pytest.approx(
        pb.cost_config.weights.obstacle * ev.terms["obstacle"], rel=1e-9)


def test_the_raw_polyline_is_scored_as_a_polyline(wall_problem):
    pb = wall_problem
    ev = evaluate(pb, pb.polyline())
    assert ev.terms["data"] == pytest.approx(0.0, abs=1e-12)
    assert ev.terms["length"] == pytest.approx(1.0, rel=1e-12)
    assert ev.metrics.length_m == pytest.approx(pb.raw_length_m, rel=1e-9)
    # Menger curvature from the circumradius, R = abc / (4 area).
    p = pb.waypoints
    a = np.linalg.norm(p[1:-1] - p[:-2], axis=1)
    b = np.linalg.norm(p[2:] - p[1:-1], axis=1)
    c = np.linalg.norm(p[2:] - p[:-2], axis=1)
    area = 0.5 * np.linalg.norm(np.cross(p[1:-1] - p[:-2], p[2:] - p[:-2]), axis=1)
    kappa = 4 * area / (a * b * c)
    assert ev.metrics.max_curvature_per_m == pytest.approx(kappa.max(), rel=1e-9)
    np.testing.assert_allclose(menger_curvature(p)[1:-1], kappa, rtol=1e-9, atol=1e-15)
    assert ev.metrics.max_accel_mps2 == pytest.approx(
        pb.cost_config.limits.v_cruise_mps**2 * kappa.max(), rel=1e-9)


def test_evaluation_is_deterministic_and_frozen(paper_problem):
    spline = paper_problem.spline_from_knots(paper_problem.chord_knots())
    a, b = evaluate(paper_problem, spline), evaluate(paper_problem, spline)
    assert a == b
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.total = 0.0  # type: ignore[misc]


def test_warm_up_runs_once_per_process(monkeypatch):
    assert warm_up() is None

    def boom(*args, **kwargs):
        raise AssertionError("warm_up ran again")

    monkeypatch.setattr(evaluation, "evaluate", boom)
    monkeypatch.setattr(evaluation, "cost_and_gradient", boom)
    assert warm_up() is None

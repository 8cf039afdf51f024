"""Problem: waypoints, parameters, knots and the pinned fit, checked against scipy."""

import dataclasses

import numpy as np
import pytest
from scipy.interpolate import BSpline

from uav_spline_env.config import CostConfig, CostWeights, SplineConfig
from uav_spline_env.cost import TERMS
from uav_spline_env.planner import PlannerConfig
from uav_spline_env.problem import Problem
from uav_spline_env.scenarios import wall_gap


def _pinned_lsq(knots, params, points, degree=3):
    """Least-squares control points with the end points fixed, from scipy's design matrix."""
    B = BSpline.design_matrix(params, knots, degree).toarray()
    rhs = points - np.outer(B[:, 0], points[0]) - np.outer(B[:, -1], points[-1])
    mid = np.linalg.lstsq(B[:, 1:-1], rhs, rcond=None)[0]
    return np.vstack([points[0], mid, points[-1]])


def _track(n=25):
    t = np.linspace(0.0, 1.0, n)
    return np.column_stack([2000 * t, 1800 * t**2, 20 + 180 * np.sqrt(t)])


@pytest.mark.parametrize(
    "waypoints",
    [np.zeros((5, 2)), np.zeros((1, 3)), np.zeros(3), np.zeros((2, 3, 1))],
    ids=["two-columns", "one-point", "flat", "3d"],
)
def test_bad_waypoints_are_refused(waypoints):
    with pytest.raises(ValueError, match=r"waypoints must be \(W >= 2, 3\)"):
        Problem(wall_gap(), waypoints)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_waypoints_are_refused(bad):
    # Solvers returned J = nan with collision_free True from such a track.
    with pytest.raises(ValueError, match=r"waypoints\[1\]: must be finite"):
        Problem(wall_gap(), [[5, 5, 10], [50, bad, 10], [95, 90, 20]])


def test_unknown_parameterization_is_refused():
    with pytest.raises(ValueError, match="unknown parameterization 'bogus'"):
        Problem(wall_gap(), _track(), SplineConfig(parameterization="bogus"))


def test_waypoints_are_a_read_only_copy():
    wp = _track()
    pb = Problem(wall_gap(), wp)
    wp[3] = 0.0
    np.testing.assert_array_equal(pb.waypoints, _track())
    for arr in (pb.waypoints, pb.params):
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 1.0
    assert Problem(wall_gap(), [tuple(p) for p in _track()]).waypoints.shape == (25, 3)


@pytest.mark.parametrize("method", ["chord", "centripetal", "uniform"])
def test_parameters_follow_the_configured_rule(method):
    wp = _track()
    pb = Problem(wall_gap(), wp, SplineConfig(parameterization=method))
    seg = np.linalg.norm(np.diff(wp, axis=0), axis=1)
    steps = {"chord": seg, "centripetal": np.sqrt(seg), "uniform": np.ones_like(seg)}[method]
    expected = np.r_[0.0, np.cumsum(steps)] / steps.sum()
    np.testing.assert_allclose(pb.params, expected, atol=1e-14)
    assert pb.raw_length_m == pytest.approx(seg.sum(), rel=1e-12)


def test_coincident_waypoints_get_uniform_parameters():
    pb = Problem(wall_gap(), np.tile([10.0, 20.0, 30.0], (4, 1)))
    np.testing.assert_allclose(pb.params, np.linspace(0, 1, 4))
    assert pb.raw_length_m > 0


@pytest.mark.parametrize("n_samples", [256, 33])
def test_cost_samples_are_a_trapezoidal_rule(n_samples):
    cfg = CostConfig(n_samples=n_samples, samples_per_span=0)
    pb = Problem(wall_gap(), _track(), cost_config=cfg)
    u = pb.sample_params
    np.testing.assert_allclose(u, np.linspace(0, 1, n_samples))
    assert pb.sample_weights.sum() == pytest.approx(1.0, rel=1e-12)
    f = np.cos(3 * u) + u**3
    assert pb.sample_weights @ f == pytest.approx(np.trapezoid(f, u), rel=1e-12)
    np.testing.assert_array_equal(pb.eval_params, np.r_[u, pb.params])


def test_weights_follow_the_cost_config_in_term_order():
    w = CostWeights(data=2.0, curvature=3.0, dynamics=4.0, length=5.0, knots=6.0, obstacle=7.0)
    pb = Problem(wall_gap(), _track(), cost_config=CostConfig(weights=w))
    np.testing.assert_array_equal(pb.weight_vector, [getattr(w, t) for t in TERMS])


@pytest.mark.parametrize(("degree", "n_control"), [(3, 14), (2, 8), (3, 4)])
def test_knot_vectors_are_clamped_and_fit_scipy(degree, n_control):
    pb = Problem(wall_gap(), _track(), SplineConfig(degree=degree, n_control=n_control))
    assert (pb.degree, pb.n_control, pb.n_interior) == (degree, n_control, n_control - degree - 1)
    for interior in (pb.uniform_knots(), pb.chord_knots()):
        assert interior.shape == (pb.n_interior,)
        t = pb.full_knots(interior)
        assert len(t) == n_control + degree + 1
        np.testing.assert_array_equal(t[: degree + 1], 0.0)
        np.testing.assert_array_equal(t[-degree - 1 :], 1.0)
        np.testing.assert_array_equal(t[degree + 1 : -degree - 1], interior)
        BSpline(t, np.zeros((n_control, 3)), degree)  # scipy accepts it
    np.testing.assert_allclose(np.diff(np.r_[0, pb.uniform_knots(), 1]), 1 / (pb.n_interior + 1))
    batch = pb.full_knots(np.tile(pb.uniform_knots(), (5, 1)))
    assert batch.shape == (5, n_control + degree + 1)


def test_repair_sorts_and_spaces_any_knots(paper_problem):
    pb = paper_problem
    rng = np.random.default_rng(4)
    bad = np.vstack([np.full(pb.n_interior, 0.5), rng.uniform(-1, 2, pb.n_interior),
                     np.r_[np.zeros(5), np.ones(pb.n_interior - 5)]])
    fixed = pb.repair(bad)
    assert fixed.shape == bad.shape
    gaps = np.diff(np.column_stack([np.zeros(3), fixed, np.ones(3)]), axis=1)
    assert np.all(gaps >= pb.min_gap - 1e-12)
    assert pb.min_gap == pytest.approx(pb.spline.min_gap_fraction / (pb.n_interior + 1))
    np.testing.assert_allclose(pb.repair(pb.uniform_knots()), pb.uniform_knots(), atol=1e-15)


def test_chord_knots_are_piegl_tiller_averages(paper_problem):
    pb = paper_problem
    u, n, k = pb.params, pb.n_control, pb.degree
    d = len(u) / (n - k)
    expected = []
    for j in range(1, n - k):
        i = int(j * d)
        a = j * d - i
        expected.append((1 - a) * u[i - 1] + a * u[i])
    assert np.diff(np.r_[0, expected, 1]).min() >= pb.min_gap  # no repair needed here
    np.testing.assert_allclose(pb.chord_knots(), expected, atol=1e-12)


@pytest.mark.parametrize("fixture", ["paper_problem", "wall_problem"])
def test_fit_is_the_pinned_least_squares_fit(fixture, request):
    pb: Problem = request.getfixturevalue(fixture)
    interior = pb.chord_knots()
    c = pb.fit(interior)
    assert c.shape == (pb.n_control, 3)
    np.testing.assert_array_equal(c[[0, -1]], pb.waypoints[[0, -1]])
    # The tiny regulariser moves the control points by millimetres on a 2 km path.
    expected = _pinned_lsq(pb.full_knots(interior), pb.params, pb.waypoints)
    np.testing.assert_allclose(c, expected, atol=0.02)
    spline = pb.spline_from_knots(interior)
    np.testing.assert_array_equal(spline.knots, pb.full_knots(interior))
    u = np.linspace(0, 1, 201)
    np.testing.assert_allclose(spline(u), BSpline(spline.knots, c, 3)(u), atol=1e-9)
    np.testing.assert_allclose(spline(np.array([0.0, 1.0])),
                               [pb.scenario.start, pb.scenario.goal], atol=1e-9)


def test_batched_fit_and_cost_match_one_by_one(wall_problem):
    pb = wall_problem
    rng = np.random.default_rng(7)
    interior = pb.repair(pb.chord_knots() + rng.normal(0, 0.02, (4, pb.n_interior)))
    res, c = pb.cost_of_knots(interior)
    assert c.shape == (4, pb.n_control, 3) and res.total.shape == (4,)
    for i in range(4):
        np.testing.assert_allclose(c[i], pb.fit(interior[i]), atol=1e-9)
        np.testing.assert_allclose(pb.fit(interior[i], pb.full_knots(interior[i])), c[i])
    one, c1 = pb.cost_of_knots(interior[0])  # a single vector is a batch of one
    assert one.total.shape == (1,) and c1.shape == (1, pb.n_control, 3)
    assert one.total[0] == pytest.approx(res.total[0], rel=1e-9)
    s = pb.spline_from_knots(interior[0])
    assert pb.cost(s.knots, s.control_points).total[0] == pytest.approx(res.total[0], rel=1e-9)


def test_polyline_passes_through_every_waypoint():
    wp = _track(12)
    wp = np.insert(wp, 5, wp[5], axis=0)  # a repeated waypoint
    pb = Problem(wall_gap(), wp)
    poly = pb.polyline()
    assert poly.degree == 1 and len(poly.control_points) == len(wp) - 1
    assert np.all(np.diff(poly.knots[1:-1]) > 0)
    np.testing.assert_allclose(poly.to_scipy()(pb.params), wp, atol=1e-9)
    np.testing.assert_allclose(poly(pb.params), wp, atol=1e-9)


def test_planned_problem_joins_start_to_goal(wall_problem):
    pb = wall_problem
    np.testing.assert_array_equal(pb.waypoints[0], pb.scenario.start)
    np.testing.assert_array_equal(pb.waypoints[-1], pb.scenario.goal)
    assert pb.params[0] == 0.0 and pb.params[-1] == 1.0 and np.all(np.diff(pb.params) >= 0)


def test_file_track_gets_its_ends_and_is_densified():
    sc = wall_gap()
    inner = [(500.0, 100.0, 50.0), (990.0, 890.0, 100.0), (1500.0, 1700.0, 150.0)]
    pb = Problem.from_scenario(dataclasses.replace(sc, waypoints=tuple(inner)),
                               planner=PlannerConfig(max_spacing_m=80.0))
    wp = pb.waypoints
    np.testing.assert_array_equal(wp[0], sc.start)
    np.testing.assert_array_equal(wp[-1], sc.goal)
    assert np.linalg.norm(np.diff(wp, axis=0), axis=1).max() <= 80.0 + 1e-9
    corners = np.vstack([sc.start, inner, sc.goal])
    rows = [int(np.argmin(np.linalg.norm(wp - p, axis=1))) for p in corners]
    assert rows == sorted(rows)
    np.testing.assert_allclose(wp[rows], corners, atol=1e-9)  # same polyline, more points
    assert pb.raw_length_m == pytest.approx(
        np.linalg.norm(np.diff(corners, axis=0), axis=1).sum(), rel=1e-12)


def test_file_track_that_already_has_its_ends_is_kept():
    sc = wall_gap()
    track = np.linspace(sc.start, sc.goal, 40)
    track[0] += 1e-12  # within rounding of the start: snapped, not duplicated
    pb = Problem.from_scenario(dataclasses.replace(sc, waypoints=tuple(map(tuple, track))))
    assert len(pb.waypoints) == 40
    np.testing.assert_array_equal(pb.waypoints[0], sc.start)


@pytest.mark.parametrize(("n_control", "expected"), [(14, 256), (19, 256), (21, 288), (162, 2544)])
def test_cost_samples_grow_with_the_knot_spans(n_control, expected):
    # At least 16 samples per knot span, so an escalated spline is not scored between them.
    pb = Problem(wall_gap(), _track(), spline=SplineConfig(n_control=n_control))
    assert len(pb.sample_params) == expected
    assert len(np.unique(pb.full_knots(pb.uniform_knots()))) - 1 == n_control - 3


def test_from_scenario_passes_the_settings_on():
    spline, cfg = SplineConfig(n_control=9), CostConfig(n_samples=64, samples_per_span=0)
    pb = Problem.from_scenario(wall_gap(), spline=spline, cost_config=cfg)
    assert pb.spline == spline and pb.cost_config == cfg
    assert pb.fit(pb.chord_knots()).shape == (9, 3) and len(pb.sample_params) == 64
    default = Problem.from_scenario(wall_gap())
    assert default.spline == SplineConfig() and default.cost_config == CostConfig()

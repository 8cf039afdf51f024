"""The cost J: batching, gradient, term behaviour."""

import dataclasses

import numpy as np
import pytest

from uav_spline_env.bspline import Spline
from uav_spline_env.config import CostConfig, CostWeights
from uav_spline_env.cost import (
    TERMS,
    cost,
    cost_and_gradient,
    gradient_bases,
    lower_bound,
    menger_curvature,
)
from uav_spline_env.problem import Problem
from uav_spline_env.scenarios import paper_like


def test_batched_cost_equals_one_by_one(paper_problem):
    pb = paper_problem
    rng = np.random.default_rng(0)
    interior = pb.repair(pb.chord_knots() + rng.normal(0, 0.02, (16, pb.n_interior)))
    batch, c = pb.cost_of_knots(interior)
    for i in range(16):
        one = pb.cost(pb.full_knots(interior[i]), pb.fit(interior[i]))
        assert one.total[0] == pytest.approx(batch.total[i], rel=1e-9)
        for name in TERMS:
            assert one.terms[name][0] == pytest.approx(batch.terms[name][i], rel=1e-8, abs=1e-12)
        np.testing.assert_allclose(c[i], pb.fit(interior[i]), atol=1e-9)


@pytest.mark.parametrize("fixture", ["paper_problem", "wall_problem"])
def test_gradient_matches_finite_differences(fixture, request):
    pb: Problem = request.getfixturevalue(fixture)
    knots = pb.full_knots(pb.chord_knots())
    c = pb.fit(pb.chord_knots())
    mats = gradient_bases(pb, knots)
    J, g = cost_and_gradient(pb, knots, c, mats)
    assert J == pytest.approx(pb.cost(knots, c).total[0], rel=1e-10)
    rng = np.random.default_rng(1)
    _check_directions(pb, knots, c, mats, g, rng)
    # A curve pushed out of the airspace near the start exercises the airspace penalty.
    out = c.copy()
    out[1] -= [60.0, 60.0, 0.0]
    u = np.linspace(0, 0.05, 50)
    assert pb.scenario.bounds_distance(Spline(knots, c)(u)).min() > -1e-9
    assert pb.scenario.bounds_distance(Spline(knots, out)(u)).min() < -1.0
    J_out, g_out = cost_and_gradient(pb, knots, out, mats)
    assert J_out == pytest.approx(pb.cost(knots, out).total[0], rel=1e-10)
    assert J_out > J
    _check_directions(pb, knots, out, mats, g_out, rng)


def _check_directions(pb, knots, c, mats, g, rng):
    for _ in range(5):
        direction = rng.normal(size=c.shape)
        eps = 1e-4
        fd = (
            cost_and_gradient(pb, knots, c + eps * direction, mats)[0]
            - cost_and_gradient(pb, knots, c - eps * direction, mats)[0]
        ) / (2 * eps)
        assert (g * direction).sum() == pytest.approx(fd, rel=1e-4, abs=1e-6)


def test_terms_are_nonnegative_and_weights_combine(paper_problem):
    pb = paper_problem
    knots = pb.full_knots(pb.chord_knots())
    res = pb.cost(knots, pb.fit(pb.chord_knots()))
    assert all(res.terms[t][0] >= 0 for t in TERMS)
    w = pb.cost_config.weights
    assert res.total[0] == pytest.approx(sum(getattr(w, t) * res.terms[t][0] for t in TERMS))
    # Uniform knots have zero knot-regularity cost.
    uk = pb.full_knots(pb.uniform_knots())
    assert pb.cost(uk, pb.fit(pb.uniform_knots())).terms["knots"][0] == pytest.approx(
        0.0, abs=1e-12
    )


def test_obstacle_term_vanishes_far_from_obstacles_and_grows_inside(paper_problem):
    pb = paper_problem
    s = pb.spline_from_knots(pb.chord_knots())
    far = Problem(dataclasses.replace(pb.scenario, obstacles=()), pb.waypoints)
    assert far.cost(s.knots, s.control_points).terms["obstacle"][0] == 0.0
    near = pb.cost(s.knots, s.control_points).terms["obstacle"][0]
    assert near > 0  # the chord fit of this scenario cuts into the margin band


def test_per_sample_obstacle_shares_sum_to_the_term(paper_problem):
    pb = paper_problem
    rng = np.random.default_rng(4)
    interior = pb.repair(pb.chord_knots() + 0.02 * rng.standard_normal((5, pb.n_interior)))
    res, _ = pb.cost_of_knots(interior, samples=True)
    shares = res.samples["obstacle"]
    assert shares.shape == (5, len(pb.sample_params)) and (shares >= 0).all()
    np.testing.assert_allclose(shares.sum(axis=1), res.terms["obstacle"], rtol=1e-12)
    # Zero exactly where the sample is beyond the band and inside the airspace.
    reach = pb.scenario.buffer + pb.cost_config.clearance_margin_m
    clear = (res.samples["clearance"] >= reach) & (res.samples["bounds"] >= 0)
    assert clear.any() and (~clear).any()
    assert (shares[clear] == 0).all() and (shares[~clear] > 0).all()
    # Without samples the batch's J is the same.
    np.testing.assert_array_equal(pb.cost_of_knots(interior)[0].total, res.total)


def test_polyline_curvature_is_menger():
    p = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0]], float)
    # Circle through the three points has radius sqrt(2)/2.
    np.testing.assert_allclose(menger_curvature(p), [0, np.sqrt(2), 0])


def test_polyline_cost_counts_its_corners(paper_problem):
    pb = paper_problem
    poly = pb.polyline()
    res = cost(pb, poly.knots, poly.control_points, 1)
    assert res.terms["data"][0] == pytest.approx(0.0, abs=1e-12)
    assert res.terms["curvature"][0] > 0


def test_a_shared_knot_vector_scores_a_batch_of_control_points(paper_problem):
    pb = paper_problem
    knots = pb.full_knots(pb.chord_knots())
    c = pb.fit(pb.chord_knots())
    batch = pb.cost(knots, np.stack([c, c + 1.0]))
    for i, ci in enumerate((c, c + 1.0)):
        assert batch.total[i] == pytest.approx(pb.cost(knots, ci).total[0], rel=1e-12)


def test_a_stall_is_scored_the_same_by_the_cost_and_its_gradient(paper_problem):
    # The second control point on the first: the curve leaves the start at rest and turns
    # there, a curvature without bound that J must not score as free.
    pb = paper_problem
    knots = pb.full_knots(pb.chord_knots())
    c = pb.fit(pb.chord_knots())
    J_fit = pb.cost(knots, c).total[0]
    stall = c.copy()
    stall[1] = stall[0]
    J = pb.cost(knots, stall).total[0]
    assert J > 1e9 * J_fit
    assert cost_and_gradient(pb, knots, stall, gradient_bases(pb, knots))[0] == pytest.approx(
        J, rel=1e-9
    )


def test_polyline_obstacle_term_is_taken_along_its_segments(paper_problem):
    pb = paper_problem
    poly = pb.polyline()
    res = cost(pb, poly.knots, poly.control_points, 1)
    # The same integrand, by a 0.25 m midpoint rule along every segment.
    a, b = poly.control_points[:-1], poly.control_points[1:]
    seg = np.linalg.norm(b - a, axis=1)
    pts, ds = [], []
    for ai, bi, L in zip(a, b, seg, strict=True):
        n = max(int(L / 0.25), 1)
        pts.append(ai + ((np.arange(n) + 0.5) / n)[:, None] * (bi - ai))
        ds.append(np.full(n, L / n))
    m = pb.cost_config.clearance_margin_m
    x = np.maximum(pb.scenario.buffer + m - pb.scenario.signed_distance(np.vstack(pts)), 0) / m
    dense = np.sum((x**2 + x**4) * np.concatenate(ds)) / m
    assert dense > 1.0
    assert res.terms["obstacle"][0] == pytest.approx(dense, rel=0.05)


@pytest.mark.parametrize("n_obstacles", [0, 3, 25])
def test_no_spline_scores_below_the_lower_bound(n_obstacles):
    # Random placements, and control points far off the fit (curves that wander and detour).
    p = Problem.from_scenario(paper_like(31 + n_obstacles, n_obstacles=n_obstacles))
    rng = np.random.default_rng(n_obstacles)
    interior = p.repair(np.sort(rng.uniform(0, 1, (64, p.n_interior)), axis=1))
    res, c = p.cost_of_knots(interior)
    c = c + rng.normal(0.0, 30.0, c.shape) * np.r_[0, np.ones(p.n_control - 2), 0][:, None]
    wild = cost(p, p.full_knots(interior), c, p.degree)
    bound = lower_bound(p)
    assert bound > 0
    assert res.total.min() >= bound * (1 - 1e-3) and wild.total.min() >= bound * (1 - 1e-3)


def test_the_lower_bound_is_tight_for_a_straight_clear_track():
    p = Problem.from_scenario(paper_like(7, n_obstacles=0))
    j0 = p.cost_of_knots(p.chord_knots()[None])[0].total[0]
    assert lower_bound(p) <= j0 <= 1.01 * lower_bound(p)
    # A track with a detour: its straight start-goal distance is shorter than the track.
    bent = Problem.from_scenario(paper_like(7))
    assert lower_bound(bent) < bent.cost_config.weights.length


def test_the_bound_holds_to_the_quadrature_for_straight_curves_with_uneven_knots():
    # The least-J curves under the length term alone: on the straight start-goal line, the
    # control points in order, the knots clustered (an uneven speed, which the trapezoidal
    # length underrates most; the other terms would add far more than it loses).
    weights = CostWeights(data=0, curvature=0, dynamics=0, knots=0, obstacle=0)
    p = Problem.from_scenario(paper_like(7, n_obstacles=0),
                              cost_config=dataclasses.replace(CostConfig(), weights=weights))
    rng = np.random.default_rng(0)
    start, goal = p.waypoints[0], p.waypoints[-1]
    interior = p.repair(np.sort(rng.beta(0.3, 0.3, (256, p.n_interior)), axis=1))
    s = np.sort(rng.uniform(0, 1, (256, p.n_control)), axis=1)
    s[:, 0], s[:, -1] = 0.0, 1.0
    c = start + s[..., None] * (goal - start)
    j = cost(p, p.full_knots(interior), c, p.degree).total
    assert 0.99 * lower_bound(p) <= j.min() < lower_bound(p)  # the documented 1 %

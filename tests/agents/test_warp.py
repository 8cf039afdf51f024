"""Knot warping: the local knot search ``ppo`` runs after its draws."""

import numpy as np
import pytest

from agents.warp import WARP_GAINS, WARP_WIDTHS, warp_search
from uav_spline_env.problem import Problem
from uav_spline_env.scenarios import paper_like


@pytest.fixture(scope="module")
def chord_start():
    p = Problem.from_scenario(paper_like(2))
    knots = p.chord_knots()
    c = p.fit(knots)
    res = p.cost(p.full_knots(knots), c, samples=True)
    return p, knots, c, float(res.total[0]), res.samples["obstacle"][0]


def test_warping_lowers_j_and_returns_an_honest_spline(chord_start, cost_batches):
    p, knots, c, j, shares = chord_start
    assert shares.any()  # the chord fit cuts into the band here
    out = warp_search(p, knots, c, j, shares)
    assert out.cost < j
    batch = WARP_WIDTHS.size * WARP_GAINS.size
    assert [len(b) for b in cost_batches] == [batch] * (out.evaluations // batch)
    assert out.evaluations in (batch, 2 * batch)
    np.testing.assert_array_equal(out.knots, p.repair(out.knots))
    np.testing.assert_allclose(out.control_points, p.fit(out.knots), atol=1e-9)
    recomputed = p.cost(p.full_knots(out.knots), out.control_points).total[0]
    assert recomputed == pytest.approx(out.cost, rel=1e-12)


def test_warping_gathers_knots_where_the_curve_breaks_the_band(chord_start, cost_batches):
    p, knots, c, j, shares = chord_start
    warp_search(p, knots, c, j, shares, rounds=1)
    (first,) = cost_batches
    hit = p.sample_params[shares > 0.01 * shares.max()]

    def near(k):
        return (np.abs(k[..., :, None] - hit).min(axis=-1) < 0.02).sum(axis=-1)

    assert (near(first) >= near(knots)).all() and near(first).max() > near(knots)


def test_a_clear_curve_or_no_rounds_is_returned_as_given(chord_start, cost_batches):
    p, knots, c, j, shares = chord_start
    for out in (warp_search(p, knots, c, j, np.zeros_like(shares)),
                warp_search(p, knots, c, j, shares, rounds=0)):
        assert out.evaluations == 0 and out.cost == j
        assert out.knots is knots and out.control_points is c
    assert cost_batches == []
    # Only while the obstacle term is at least ``min_share`` of J.
    share = p.cost_config.weights.obstacle * shares.sum() / j
    assert warp_search(p, knots, c, j, shares, min_share=share * 1.001).evaluations == 0
    assert warp_search(p, knots, c, j, shares, min_share=share * 0.999).evaluations > 0
    bad = shares.copy()
    bad[np.argmax(bad)] = np.nan
    assert warp_search(p, knots, c, j, bad).evaluations == 0
    # A start no warp improves on is kept: one round, then the search stops.
    out = warp_search(p, knots, c, -np.inf, shares)
    assert out.cost == -np.inf and out.knots is knots
    assert out.evaluations == WARP_WIDTHS.size * WARP_GAINS.size


def test_a_nan_candidate_does_not_end_the_round(chord_start, monkeypatch):
    # numpy's argmin picks the first NaN; the search must pick the best finite J instead.
    p, knots, c, j, shares = chord_start
    original = Problem.cost_of_knots

    def first_is_nan(self, interior, samples=False):
        res, cc = original(self, interior, samples)
        res.total[0] = np.nan
        return res, cc

    monkeypatch.setattr(Problem, "cost_of_knots", first_is_nan)
    out = warp_search(p, knots, c, j, shares)
    assert np.isfinite(out.cost) and out.cost < j

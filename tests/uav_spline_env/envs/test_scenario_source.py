"""Prepared scenarios and their observation features."""

import numpy as np

from uav_spline_env.envs.scenario_source import GAP_FEATURES, gap_features, prepare
from uav_spline_env.scenarios import paper_like


def test_gap_features_follow_the_knot_gaps():
    e = prepare(paper_like(1002))
    p, t = e.problem, e.chord_knots
    g = e.chord_gap_features
    assert g.shape == (len(t) + 1, len(GAP_FEATURES))
    assert np.all(np.abs(g) <= 1.0)
    # Recompute the clearance column by hand: least banded clearance of the cost samples
    # in each gap [t_i, t_{i+1}), squashed as documented.
    res = p.cost(e.chord_full_knots, e.chord_control_points, samples=True)
    b, m = p.scenario.buffer, p.cost_config.clearance_margin_m
    d = np.minimum(res.samples["clearance"][0], b + m)
    edges = np.r_[0.0, t, np.inf]
    for i in range(len(t) + 1):
        inside = (p.sample_params >= edges[i]) & (p.sample_params < edges[i + 1])
        assert inside.any()
        assert g[i, 3] == np.tanh((d[inside].min() - b) / m)
    # The features move with the knots: other knots, other gaps, other values.
    other = p.repair(np.linspace(0.05, 0.95, len(t)))
    full = p.full_knots(other)
    g2 = gap_features(p, other, p.cost(full, p.fit(other), samples=True))
    assert g2.shape == g.shape and not np.allclose(g2, g)


def test_gap_features_of_an_empty_gap_are_neutral():
    e = prepare(paper_like(1002))
    p = e.problem
    # Two interior knots between consecutive waypoints leave a gap with no waypoint in it.
    u = p.params
    k = np.sort(np.r_[e.chord_knots[:-2], u[5] + 0.25 * (u[6] - u[5]), u[5] + 0.5 * (u[6] - u[5])])
    k = p.repair(k)
    res = p.cost(p.full_knots(k), p.fit(k), samples=True)
    g = gap_features(p, k, res)
    gw = np.searchsorted(k, u, side="right")
    empty = np.setdiff1d(np.arange(len(k) + 1), gw)
    assert len(empty)
    np.testing.assert_array_equal(g[empty][:, [0, 4]], 0.0)
    np.testing.assert_array_equal(g[empty][:, 1], np.tanh(1.0))

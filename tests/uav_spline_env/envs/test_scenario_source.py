"""Prepared scenarios and their observation features."""

import numpy as np

from uav_spline_env.envs.scenario_source import (
    GAP_FEATURES,
    RAW_CLEARANCE_SCALE_M,
    RAW_SAMPLES_PER_BIN,
    _raw_path_bins,
    _turning_angles,
    gap_features,
    path_features,
    prepare,
)
from uav_spline_env.io import scenario_from_dict
from uav_spline_env.problem import Problem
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


def _reference_turning_angles(points):
    a = np.zeros(len(points))
    if len(points) < 3:
        return a
    d = np.diff(points, axis=0)
    n = np.linalg.norm(d, axis=1)
    ok = n > 1e-12
    e = np.divide(d, n[:, None], out=np.zeros_like(d), where=ok[:, None])
    cos = np.clip((e[:-1] * e[1:]).sum(axis=1), -1.0, 1.0)
    a[1:-1] = np.where(ok[:-1] & ok[1:], np.arccos(cos), 0.0)
    return a


def _reference_path_features(p, n_bins):
    # The documented formulas with plain numpy (np.interp, ufunc.at); the same distances.
    u, wp = p.params, p.waypoints
    b = np.minimum((u * n_bins).astype(np.intp), n_bins - 1)
    turn = np.zeros(n_bins)
    np.maximum.at(turn, b, _reference_turning_angles(wp) / np.pi)
    counts = np.bincount(b, minlength=n_bins).astype(float)
    density = np.tanh(counts / (len(u) / n_bins) - 1.0)
    su = (np.arange(n_bins * RAW_SAMPLES_PER_BIN) + 0.5) / (n_bins * RAW_SAMPLES_PER_BIN)
    keep = np.r_[True, np.diff(u) > 0]
    pts = np.stack([np.interp(su, u[keep], wp[keep, i]) for i in range(3)], axis=-1)
    buffer = p.scenario.buffer
    d = np.minimum(p.scenario.signed_distance(pts), buffer + 10 * RAW_CLEARANCE_SCALE_M)
    dmin = d.reshape(n_bins, RAW_SAMPLES_PER_BIN).min(axis=1)
    clearance = np.tanh((dmin - buffer) / RAW_CLEARANCE_SCALE_M)
    return np.stack([turn, density, clearance], axis=-1)


def _reference_gap_features(p, knots, res):
    cfg, b = p.cost_config, p.scenario.buffer
    m, smp = cfg.clearance_margin_m, res.samples
    out = np.zeros((len(knots) + 1, len(GAP_FEATURES)))
    out[:, [1, 3]] = np.tanh(1.0)
    gw = np.searchsorted(knots, p.params, side="right")
    gs = np.searchsorted(knots, p.sample_params, side="right")
    np.maximum.at(out[:, 0], gw, _reference_turning_angles(p.waypoints) / np.pi)
    raw = p.scenario.signed_distance(p.waypoints)
    np.minimum.at(out[:, 1], gw, np.tanh((np.minimum(raw, b + 1e3) - b) / RAW_CLEARANCE_SCALE_M))
    np.maximum.at(out[:, 2], gs, np.tanh(np.sqrt(smp["kappa"][0] / cfg.limits.kappa_max_per_m)))
    np.minimum.at(out[:, 3], gs, np.tanh((np.minimum(smp["clearance"][0], b + m) - b) / m))
    np.maximum.at(out[:, 4], gw, np.tanh(smp["residual"][0] / (3.0 * cfg.data_scale_m)))
    return out


def test_raw_path_features_match_the_numpy_formulas():
    # The compiled bins and interpolation against np.interp and ufunc.at: a paper-like track,
    # a track with repeated and zero-length segments (repeated parameters), and a short one.
    scenarios = [paper_like(1002), paper_like(9001)]
    wp = [[0, 0, 20], [0, 0, 20], [300, 400, 60], [300, 400, 60], [300, 400, 60],
          [900, 800, 120], [1500, 1500, 150], [2000, 1800, 200]]
    scenarios.append(scenario_from_dict(dict(
        name="repeats", bounds=[[0, 2000], [0, 2000], [0, 500]], start=[0, 0, 20],
        goal=[2000, 1800, 200], obstacles=[], waypoints=wp)))
    scenarios.append(scenario_from_dict(dict(
        name="short", bounds=[[0, 100], [0, 100], [0, 100]], start=[10, 10, 10],
        goal=[90, 90, 90], obstacles=[{"type": "box", "min": [40, 0, 0], "max": [60, 30, 100]}])))
    for s in scenarios:
        p = Problem.from_scenario(s)
        np.testing.assert_array_equal(_turning_angles(p.waypoints),
                                      _reference_turning_angles(p.waypoints))
        for n_bins in (4, 16, 48):
            np.testing.assert_array_equal(path_features(p, n_bins),
                                          _reference_path_features(p, n_bins))
        # The interpolated polyline itself, which the clearance feature's rounding can hide.
        u, wp = p.params, p.waypoints
        su = np.linspace(-0.1, 1.1, 301)
        pts = np.empty((len(su), 3))
        _raw_path_bins(u, wp, np.zeros(len(u)), su, np.zeros(4), np.zeros(4), pts)
        keep = np.r_[True, np.diff(u) > 0]
        np.testing.assert_array_equal(
            pts, np.stack([np.interp(su, u[keep], wp[keep, i]) for i in range(3)], axis=-1))
        k = p.chord_knots()
        res = p.cost(p.full_knots(k), p.fit(k), samples=True)
        np.testing.assert_array_equal(gap_features(p, k, res), _reference_gap_features(p, k, res))

"""Exact signed distances, their gradients and the clearance band."""

import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_spline_env.world import Box, ClearanceBand, Cylinder, ObstacleField, Scenario


def _surface_cylinder(c: Cylinder, n: int = 160) -> np.ndarray:
    """Dense points on the whole surface (side, top and bottom discs)."""
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    z = np.linspace(*c.z, n)
    T, Z = np.meshgrid(th, z)
    side = np.c_[
        c.center[0] + c.radius * np.cos(T).ravel(),
        c.center[1] + c.radius * np.sin(T).ravel(),
        Z.ravel(),
    ]
    r = np.linspace(0, c.radius, n // 2)
    R, T2 = np.meshgrid(r, th)
    disc = np.c_[c.center[0] + (R * np.cos(T2)).ravel(), c.center[1] + (R * np.sin(T2)).ravel()]
    caps = [np.c_[disc, np.full(len(disc), zz)] for zz in c.z]
    return np.vstack([side, *caps])


def _surface_box(b: Box, n: int = 90) -> np.ndarray:
    lo, hi = np.array(b.min), np.array(b.max)
    faces = []
    g = np.linspace(0, 1, n)
    A, B = np.meshgrid(g, g)
    for axis in range(3):
        o = [i for i in range(3) if i != axis]
        for side in (lo[axis], hi[axis]):
            p = np.zeros((A.size, 3))
            p[:, axis] = side
            p[:, o[0]] = lo[o[0]] + A.ravel() * (hi[o[0]] - lo[o[0]])
            p[:, o[1]] = lo[o[1]] + B.ravel() * (hi[o[1]] - lo[o[1]])
            faces.append(p)
    return np.vstack(faces)


def _inside(o, p):
    if isinstance(o, Cylinder):
        return (
            (np.hypot(p[:, 0] - o.center[0], p[:, 1] - o.center[1]) < o.radius)
            & (p[:, 2] > o.z[0])
            & (p[:, 2] < o.z[1])
        )
    return np.all((p > np.array(o.min)) & (p < np.array(o.max)), axis=1)


@pytest.mark.parametrize(
    "obstacle",
    [
        Cylinder(center=(10.0, -5.0), radius=7.0, z=(0.0, 30.0)),
        Box(min=(-4.0, 2.0, 0.0), max=(9.0, 6.0, 25.0)),
    ],
)
def test_signed_distance_matches_brute_force(obstacle):
    rng = np.random.default_rng(1)
    pts = rng.uniform([-30, -30, -15], [40, 30, 45], size=(300, 3))
    surf = _surface_cylinder(obstacle) if isinstance(obstacle, Cylinder) else _surface_box(obstacle)
    brute = np.sqrt(((pts[:, None, :] - surf[None]) ** 2).sum(-1)).min(axis=1)
    brute = np.where(_inside(obstacle, pts), -brute, brute)
    d = ObstacleField([obstacle]).signed_distance(pts)
    # The surface sampling step bounds the brute-force error.
    assert np.abs(d - brute).max() < 0.35


def test_min_over_obstacles_and_empty_field():
    obs = [Cylinder((0, 0), 5, (0, 10)), Box((20, 0, 0), (30, 10, 10))]
    f = ObstacleField(obs)
    p = np.array([[10.0, 0.0, 5.0], [25.0, 5.0, 5.0]])
    np.testing.assert_allclose(f.signed_distance(p), [5.0, -5.0])
    assert np.isinf(ObstacleField([]).signed_distance(p)).all()


def test_gradient_matches_finite_differences():
    obs = [Cylinder((0, 0), 5, (0, 10)), Box((20, -5, 0), (30, 10, 12))]
    f = ObstacleField(obs)
    rng = np.random.default_rng(2)
    p = rng.uniform([-15, -15, -5], [40, 20, 20], size=(400, 3))
    d, g = f.signed_distance_and_gradient(p)
    np.testing.assert_allclose(d, f.signed_distance(p))
    eps = 1e-5
    fd = np.stack(
        [
            (f.signed_distance(p + eps * e) - f.signed_distance(p - eps * e)) / (2 * eps)
            for e in np.eye(3)
        ],
        axis=1,
    )
    # Away from the medial surface (where the gradient jumps) they agree.
    ok = np.abs(np.linalg.norm(fd, axis=1) - 1) < 1e-3
    assert ok.mean() > 0.9
    np.testing.assert_allclose(g[ok], fd[ok], atol=1e-4)


@pytest.mark.parametrize("gap", [0.0, 1e-14, 1e-9, 1.0])
def test_gradient_is_a_unit_normal_right_at_the_surface(gap):
    # A norm floor of 1e-12 made the gradient 0.014 long 1e-14 m outside a cylinder's side.
    f = ObstacleField([Cylinder((0, 0), 5, (0, 10)), Box((20, -5, 0), (30, 10, 12))])
    p = np.array([[5.0 + gap, 0.0, 5.0], [0.0, 0.0, 10.0 + gap], [30.0 + gap, 0.0, 6.0],
                  [25.0, 0.0, 12.0 + gap], [30.0 + gap, 10.0 + gap, 12.0 + gap]])
    _, g = f.signed_distance_and_gradient(p)
    np.testing.assert_allclose(np.linalg.norm(g, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(g[:4], [[1, 0, 0], [0, 0, 1], [1, 0, 0], [0, 0, 1]], atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_band_is_exact_inside_reach(seed):
    rng = np.random.default_rng(seed)
    obs = []
    for _ in range(rng.integers(1, 12)):
        if rng.random() < 0.5:
            obs.append(
                Cylinder(
                    tuple(rng.uniform(0, 400, 2)),
                    float(rng.uniform(2, 40)),
                    (0.0, float(rng.uniform(10, 100))),
                )
            )
        else:
            lo = rng.uniform(0, 380, 3) * [1, 1, 0]
            obs.append(Box(tuple(lo), tuple(lo + rng.uniform(5, 80, 3))))
    f = ObstacleField(obs)
    band = ClearanceBand(
        f, np.array([[0, 400], [0, 400], [0, 120]]), reach=15.0, cell=float(rng.uniform(10, 60))
    )
    p = rng.uniform([-20, -20, -10], [420, 420, 130], size=(3000, 3))
    exact, banded = f.signed_distance(p), band.distance(p)
    near = exact < 15.0
    np.testing.assert_allclose(banded[near], exact[near], atol=1e-9)
    assert np.all(banded[~near] >= 15.0 - 1e-9)
    d_b, g_b = band.distance_and_gradient(p)
    np.testing.assert_array_equal(d_b, banded)
    _, g_exact = f.signed_distance_and_gradient(p)
    np.testing.assert_allclose(g_b[near], g_exact[near], atol=1e-9)
    # A handful of points (the single-spline case) gives the same answers.
    few = band.distance(p[:40])
    np.testing.assert_allclose(few[near[:40]], exact[:40][near[:40]], atol=1e-9)
    assert np.all(few[~near[:40]] >= 15.0 - 1e-9)


def test_band_covers_obstacles_outside_the_airspace():
    # Obstacles wholly or partly beyond the bounds, and points far outside them: the band's
    # grid covers every footprint, so it stays exact below its reach (it used to return inf).
    f = ObstacleField(
        [
            Cylinder((-60.0, 250.0), 10.0, (0.0, 100.0)),
            Box((520.0, 100.0, 0.0), (560.0, 140.0, 80.0)),
            Cylinder((1e6, 0.0), 5.0, (0.0, 10.0)),  # far away: the cell grows, not the grid
        ]
    )
    band = ClearanceBand(f, np.array([[0, 500], [0, 500], [0, 500]]), reach=15.0)
    assert max(band.shape) <= 256
    rng = np.random.default_rng(0)
    p = np.vstack(
        [
            [[-60.0, 262.0, 50.0], [-40.0, 250.0, 50.0], [565.0, 120.0, 40.0]],
            [[1e6 + 12.0, 0.0, 5.0], [1e6, 0.0, 5.0]],
            rng.uniform([-300, -300, -50], [900, 900, 300], size=(4000, 3)),
        ]
    )
    exact, banded = f.signed_distance(p), band.distance(p)
    near = exact < 15.0
    np.testing.assert_allclose(banded[near], exact[near], atol=1e-9)
    assert np.all(banded[~near] >= 15.0 - 1e-9)
    np.testing.assert_allclose(banded[:5], [2.0, 10.0, 5.0, 7.0, -5.0])


def test_band_at_nan_and_far_points():
    band = ClearanceBand(
        ObstacleField([Cylinder((50.0, 50.0), 10.0, (0.0, 80.0))]),
        np.array([[0, 100], [0, 100], [0, 100]]),
        reach=15.0,
    )
    p = np.array(
        [[np.nan, 50, 40], [50, 50, np.nan], [1e9, 50, 40], [-np.inf, 50, 40], [45, 50, 40]]
    )
    d, g = band.distance_and_gradient(p)
    np.testing.assert_array_equal(np.isnan(d), [True, True, False, False, False])
    assert np.all(d[2:4] >= 15.0) and d[4] == pytest.approx(-5.0)
    np.testing.assert_array_equal(band.distance(p), d)
    np.testing.assert_allclose(g[4], [-1.0, 0.0, 0.0])


def test_scenario_pickles_and_bounds_distance():
    s = Scenario(
        "s",
        ((0, 100), (0, 100), (0, 50)),
        (0, 0, 10),
        (100, 90, 20),
        5.0,
        (Cylinder((50, 50), 5, (0, 30)),),
    )
    s2 = pickle.loads(pickle.dumps(s))
    assert s2 == s
    p = np.array([[50.0, 60.0, 10.0], [-1.0, 50.0, 10.0]])
    np.testing.assert_allclose(s2.signed_distance(p), s.signed_distance(p))
    np.testing.assert_allclose(s.bounds_distance(p), [10.0, -1.0])


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000))
def test_scenario_signed_distance_is_the_brute_force_everywhere(seed):
    rng = np.random.default_rng(seed)
    obs = [
        Cylinder(tuple(rng.uniform(0, 400, 2)), float(rng.uniform(2, 40)), (0.0, 90.0))
        for _ in range(rng.integers(0, 6))
    ] + [
        Box(tuple(lo), tuple(lo + rng.uniform(5, 80, 3)))
        for lo in rng.uniform(0, 380, (rng.integers(0, 6), 3)) * [1, 1, 0]
    ]
    s = Scenario("s", ((0, 400), (0, 400), (0, 120)), (0, 0, 10), (400, 400, 20), 5.0, tuple(obs))
    # Far outside the airspace too, and inside obstacles (negative distances).
    p = rng.uniform([-500, -500, -50], [900, 900, 200], size=(2000, 3))
    want = ObstacleField(obs).signed_distance(p)
    np.testing.assert_allclose(s.signed_distance(p), want, rtol=1e-12, atol=1e-9)

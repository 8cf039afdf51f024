"""B-spline core against scipy.interpolate, the oracle."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline, make_lsq_spline

from uav_spline_env.bspline import (
    Spline,
    basis_matrices,
    chord_knots,
    clamp,
    evaluate_batch,
    fit_control_points,
    parameterize,
    repair_knots,
    rescale_gaps,
    uniform_knots,
    warp_knots,
)


def _random_knots(rng, P, q, degree=3):
    return clamp(repair_knots(rng.uniform(0, 1, (P, q)), 0.2 / (q + 1)), degree)


@pytest.mark.parametrize("degree", [1, 2, 3, 5])
def test_basis_matrices_match_scipy(degree):
    rng = np.random.default_rng(degree)
    t = _random_knots(rng, 1, 9, degree)[0]
    n = len(t) - degree - 1
    c = rng.normal(size=(n, 3))
    u = np.r_[0.0, np.sort(rng.uniform(0, 1, 200)), 1.0, t[degree + 1 : n]]
    mats = basis_matrices(t, u, degree, degree)
    ref = BSpline(t, c, degree)
    for d, B in enumerate(mats):
        want = ref(u, nu=d)
        np.testing.assert_allclose(B @ c, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_batched_basis_and_evaluation_match_scipy():
    rng = np.random.default_rng(0)
    T = _random_knots(rng, 7, 10)
    c = rng.normal(size=(7, 14, 3)) * 100
    u = np.linspace(0, 1, 333)
    mats = basis_matrices(T, u, 3, 3)
    ev = evaluate_batch(T, c, u, 3, 3)
    for i in range(7):
        ref = BSpline(T[i], c[i], 3)
        for d in range(4):
            want = ref(u, nu=d)
            tol = 1e-9 * np.abs(want).max()
            np.testing.assert_allclose(mats[d][i] @ c[i], want, atol=tol)
            np.testing.assert_allclose(ev[d][i], want, atol=tol)
    # One spline alone and the same spline in a batch agree.
    single = evaluate_batch(T[3], c[3], u, 3, 2)
    for d in range(3):
        np.testing.assert_allclose(single[d], ev[d][3], atol=1e-9 * np.abs(single[d]).max())


@pytest.mark.parametrize("degree", [1, 3])
def test_single_spline_at_many_points_matches_scipy(degree):
    # Many points, knots among them (span boundaries), degrees 1 and 3.
    rng = np.random.default_rng(degree)
    t = _random_knots(rng, 1, 12, degree)[0]
    c = rng.normal(size=(len(t) - degree - 1, 3)) * 500
    u = np.r_[np.linspace(0, 1, 4097), t[degree + 1 : -degree - 1]]  # knots included
    ref = BSpline(t, c, degree)
    for d, got in enumerate(evaluate_batch(t, c, u, degree, min(2, degree))):
        want = ref(u, nu=d)
        np.testing.assert_allclose(got, want, atol=1e-10 * np.abs(want).max())


def test_evaluation_in_any_parameter_order():
    rng = np.random.default_rng(11)
    T = _random_knots(rng, 3, 9)
    c = rng.normal(size=(3, 13, 3)) * 50
    u = rng.uniform(0, 1, 500)  # unsorted
    ev = evaluate_batch(T, c, u, 3, 2)
    for i in range(3):
        for d in range(3):
            want = BSpline(T[i], c[i], 3)(u, nu=d)
            np.testing.assert_allclose(ev[d][i], want, atol=1e-9 * np.abs(want).max())
    with pytest.raises(ValueError, match="max_derivative"):
        evaluate_batch(T, c, u, 3, 4)


def test_unregularised_fit_without_data_in_a_span_is_singular():
    # No parameter in the middle of [0, 1]: the control points there are undetermined, the
    # Cholesky factorisation fails and the LU fallback reports the singular system.
    t = clamp(np.linspace(0, 1, 9)[1:-1])
    x = np.r_[np.linspace(0, 0.2, 20), np.linspace(0.8, 1, 20)]
    y = np.random.default_rng(0).normal(size=(40, 3))
    with pytest.raises(np.linalg.LinAlgError):
        fit_control_points(t, x, y, pin_ends=False, regularization=0.0)
    assert np.isfinite(fit_control_points(t, x, y)).all()  # the default regulariser copes


def test_pinned_ends_survive_the_lu_fallback():
    # Few data points and no regulariser: the Cholesky factorisation fails for some of these
    # fits and the LU fallback solves them; the ends must be pinned all the same.
    rng = np.random.default_rng(1)
    solved = 0
    for _ in range(300):
        W = int(rng.integers(6, 30))
        u = np.sort(np.r_[0, rng.uniform(0, 1, W - 2), 1])
        pts = np.c_[u * 1000, rng.normal(0, 50, W), 50 + 0 * u]
        knots = clamp(np.sort(rng.uniform(0, 1, int(rng.integers(2, 20)))))
        try:
            c = fit_control_points(knots, u, pts, regularization=0.0)
        except np.linalg.LinAlgError:  # exactly singular: refused, not returned
            continue
        solved += 1
        np.testing.assert_array_equal(c[0], pts[0])
        np.testing.assert_array_equal(c[-1], pts[-1])
    assert solved > 100
    with pytest.raises(ValueError, match="regularization"):
        fit_control_points(knots, u, pts, regularization=-0.5)


def test_spline_call_and_to_scipy():
    rng = np.random.default_rng(3)
    t = _random_knots(rng, 1, 6)[0]
    s = Spline(t, rng.normal(size=(10, 3)))
    u = np.linspace(0, 1, 50)
    np.testing.assert_allclose(s(u, 2), s.to_scipy()(u, nu=2), atol=1e-9)
    assert len(s.interior_knots) == 6
    with pytest.raises(ValueError, match="expected"):
        Spline(t, np.zeros((9, 3)))


def test_spline_call_takes_parameters_of_any_shape_as_scipy_does():
    rng = np.random.default_rng(5)
    s = Spline(_random_knots(rng, 1, 6)[0], rng.normal(size=(10, 3)))
    ref = s.to_scipy()
    for u in (0.3, np.float64(1.2), np.array([0.1]), rng.uniform(-0.2, 1.2, (2, 3))):
        for nu in (0, 1, 3, 4):
            got = s(u, nu)
            assert got.shape == np.shape(ref(u, nu=nu))
            np.testing.assert_allclose(got, ref(u, nu=nu), atol=1e-9)
    for nu in (-1, 1.5, True):
        with pytest.raises(ValueError, match="nu: must be an integer >= 0"):
            s(0.5, nu)


def test_spline_refuses_non_finite_control_points():
    t = _random_knots(np.random.default_rng(6), 1, 6)[0]
    c = np.zeros((10, 3))
    c[4, 1] = np.nan
    with pytest.raises(ValueError, match=r"control_points\[4\]: must be finite"):
        Spline(t, c)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t * 2, "clamped on"),  # on [0, 2]: the cost samples only [0, 1]
        (lambda t: np.r_[t[:5], t[6], t[5], t[7:]], r"knots\[6\]: .* below"),
        (lambda t: np.r_[t[:5], [t[5]] * 4, t[9:]], "repeated more than degree"),
        (lambda t: np.r_[t[:4], 1.0, t[5:]], r"knots\[5\]: .* below"),
        (lambda t: np.r_[t[:9], 1.0, t[10:]], "strictly inside"),
        (lambda t: np.r_[t[:5], np.nan, t[6:]], r"knots\[5\]: must be finite"),
    ],
)
def test_spline_refuses_knots_scipy_would_misread(edit, message):
    t = _random_knots(np.random.default_rng(4), 1, 6)[0]
    c = np.zeros((10, 3))
    Spline(np.r_[t[:5], [t[5]] * 3, t[8:]], c)  # a knot of multiplicity 3 is a cubic's C0 corner
    with pytest.raises(ValueError, match=message):
        Spline(edit(t), c)
    with pytest.raises(ValueError, match="control_points"):
        Spline(t, np.zeros((10, 2)))


def test_shared_knots_with_a_batch_of_control_points():
    rng = np.random.default_rng(5)
    t = _random_knots(rng, 1, 6)[0]
    c = rng.normal(size=(4, 10, 3))
    u = np.linspace(0, 1, 33)
    X, V = evaluate_batch(t, c, u, 3, 1)
    for p in range(4):
        np.testing.assert_allclose(X[p], BSpline(t, c[p], 3)(u), atol=1e-12)
        np.testing.assert_allclose(V[p], BSpline(t, c[p], 3)(u, nu=1), atol=1e-10)
    X2 = evaluate_batch(np.stack([t, t]), c[0], u, 3, 0)[0]
    np.testing.assert_allclose(X2, np.stack([X[0], X[0]]), atol=1e-12)


def test_unpinned_fit_equals_make_lsq_spline():
    rng = np.random.default_rng(4)
    x = np.r_[0, np.sort(rng.uniform(0, 1, 58)), 1]
    y = rng.normal(size=(60, 3))
    t = _random_knots(rng, 1, 8)[0]
    c = fit_control_points(t, x, y, pin_ends=False, regularization=0.0)
    np.testing.assert_allclose(c, make_lsq_spline(x, y, t, 3).c, atol=1e-9)


def test_pinned_fit_is_the_constrained_least_squares_solution():
    rng = np.random.default_rng(5)
    x = np.linspace(0, 1, 40)
    y = np.cumsum(rng.normal(size=(40, 3)), axis=0)
    t = _random_knots(rng, 1, 8)[0]
    c = fit_control_points(t, x, y, regularization=0.0)
    np.testing.assert_array_equal(c[0], y[0])
    np.testing.assert_array_equal(c[-1], y[-1])
    # Same as least squares on the interior columns with the ends moved to the right side.
    B = BSpline.design_matrix(x, t, 3).toarray()
    rhs = y - np.outer(B[:, 0], y[0]) - np.outer(B[:, -1], y[-1])
    inner, *_ = np.linalg.lstsq(B[:, 1:-1], rhs, rcond=None)
    np.testing.assert_allclose(c[1:-1], inner, atol=1e-8)
    # When the data come from a spline with those ends, pinning changes nothing and
    # make_lsq_spline finds the same curve.
    c_true = rng.normal(size=(12, 3))
    data = BSpline(t, c_true, 3)(x)
    np.testing.assert_allclose(
        fit_control_points(t, x, data, regularization=0.0), c_true, atol=1e-8
    )
    np.testing.assert_allclose(make_lsq_spline(x, data, t, 3).c, c_true, atol=1e-8)


def test_batched_fit_equals_single_fits():
    rng = np.random.default_rng(6)
    x = np.linspace(0, 1, 30)
    y = rng.normal(size=(30, 3))
    T = _random_knots(rng, 5, 8)
    batch = fit_control_points(T, x, y)
    for i in range(5):
        np.testing.assert_allclose(batch[i], fit_control_points(T[i], x, y), atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-2, 3, allow_nan=False), min_size=1, max_size=20),
    st.floats(0.0, 0.9),
)
def test_repair_always_gives_valid_knots(values, frac):
    q = len(values)
    gap = frac / (q + 1)
    k = repair_knots(np.array(values), gap)
    full = np.r_[0.0, k, 1.0]
    assert np.all(np.diff(full) >= gap - 1e-12)
    # A valid vector is left alone.
    np.testing.assert_allclose(repair_knots(k, gap), k, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from([0, 1, 6, 7, 8, 10, 17, 127, 128, 158, 300]),
       st.floats(0.0, 0.9))
def test_rescaled_gaps_are_the_repaired_cumulative_sum(seed, q, frac):
    # The compiled action map against its numpy definition, bit for bit (numpy's own
    # summation order, also above 128 spans where it splits the sum).
    rng = np.random.default_rng(seed)
    gap = frac / (q + 1)
    gaps = rng.uniform(0.01, 1.0, q + 1)
    gaps /= gaps.sum()
    scale = np.exp(rng.uniform(-2.5, 2.5, (5, q + 1)))
    g = gaps * scale
    g /= g.sum(axis=-1, keepdims=True)
    expected = repair_knots(np.cumsum(g, axis=-1)[:, :-1], gap)
    np.testing.assert_array_equal(rescale_gaps(gaps, scale, gap), expected)


def test_rescaled_gaps_refuse_bad_shapes():
    with pytest.raises(ValueError):
        rescale_gaps(np.full(4, 0.25), np.ones((2, 3)), 0.01)
    with pytest.raises(ValueError):
        rescale_gaps(np.full(4, 0.25), np.ones((2, 4)), 0.3)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 100_000), st.integers(2, 80))
def test_fit_never_singular_even_with_clustered_knots(seed, W):
    rng = np.random.default_rng(seed)
    q = 10
    # Knots crammed into a tiny interval, data far fewer than control points at times.
    interior = repair_knots(0.5 + rng.uniform(-1e-3, 1e-3, q), 1e-6)
    x = np.linspace(0, 1, W)
    y = rng.normal(size=(W, 3))
    c = fit_control_points(clamp(interior), x, y)
    assert np.isfinite(c).all()


def test_parameterizations():
    p = np.array([[0, 0, 0], [1, 0, 0], [1, 3, 0], [1, 3, 0], [5, 3, 0]], float)
    np.testing.assert_allclose(parameterize(p, "chord"), [0, 1 / 8, 4 / 8, 4 / 8, 1])
    np.testing.assert_allclose(parameterize(p, "uniform"), np.linspace(0, 1, 5))
    c = parameterize(p, "centripetal")
    np.testing.assert_allclose(c, np.cumsum([0, 1, np.sqrt(3), 0, 2]) / (3 + np.sqrt(3)))
    with pytest.raises(ValueError, match="unknown"):
        parameterize(p, "foo")


def test_knot_rules():
    np.testing.assert_allclose(uniform_knots(8), [0.2, 0.4, 0.6, 0.8])
    u = np.linspace(0, 1, 41) ** 2
    k = chord_knots(u, 14)
    assert len(k) == 10 and np.all(np.diff(k) > 0)
    # Piegl & Tiller eq. 9.69 with d = W / (n - p).
    d = 41 / (14 - 3)
    for j in range(1, 11):
        i = int(j * d)
        a = j * d - i
        assert k[j - 1] == pytest.approx((1 - a) * u[i - 1] + a * u[i])


@pytest.mark.parametrize("W", [2, 3, 7, 11])
def test_chord_knots_of_few_points_spread_over_them(W):
    # No more points than knot spans (11 for 14 control points): eq. 9.69 would pile the
    # first knots onto 0 (2 points gave five knots within 0.05 of it and a 1e7 J on a line).
    u = np.linspace(0, 1, W) ** 2
    k = chord_knots(u, 14)
    expected = np.interp(np.arange(1, 11) * (W - 1) / 11, np.arange(W), u)
    np.testing.assert_allclose(k, expected)
    if W == 2:
        np.testing.assert_allclose(k, uniform_knots(14))
    assert np.diff(np.r_[0.0, k, 1.0]).min() > 0.005


def _warp_oracle(interior, density, width, gain, fine=400_001):
    """warp_knots restated on a fine grid: G exact, B the sampled smoothed density's
    trapezoidal distribution (linear between samples), quantiles by interpolation."""
    S, q = len(density), len(interior)
    u = np.linspace(0.0, 1.0, S)
    w = width / (q + 1)
    half = int(np.ceil(3 * w * (S - 1)))
    kern = np.exp(-0.5 * (np.arange(-half, half + 1) / (S - 1) / w) ** 2)
    bump = np.convolve(density, kern)[half:half + S]  # centred, cut at the ends
    B = np.r_[0.0, np.cumsum(bump[1:] + bump[:-1])]
    x = np.linspace(0.0, 1.0, fine)
    G = np.interp(x, np.r_[0.0, interior, 1.0], np.arange(q + 2) / (q + 1))
    F = (G + gain * np.interp(x, u, B / B[-1])) / (1 + gain)
    return np.interp(np.arange(1, q + 1) / (q + 1), F, x)


def test_warp_knots_matches_a_fine_grid_restatement():
    rng = np.random.default_rng(3)
    interior = np.sort(rng.uniform(0.02, 0.98, 10))
    density = rng.random(256) * (rng.random(256) < 0.06)
    widths, gains = np.array([1 / 16, 1 / 4, 1.0]), np.array([0.1, 1.0, 3.0])
    out = warp_knots(interior, density, widths, gains)
    assert out.shape == (9, 10)
    for k, (w, g) in enumerate((w, g) for w in widths for g in gains):  # widths outermost
        np.testing.assert_allclose(out[k], _warp_oracle(interior, density, w, g), atol=1e-5)


def test_warp_knots_gathers_knots_where_the_density_lies():
    interior = uniform_knots(14, 3)  # 10 knots at multiples of 1/11
    density = np.zeros(256)
    density[150:160] = 1.0  # around u = 0.6
    gains = np.array([0.0, 0.1, 0.3, 1.0, 3.0, 10.0])
    out = warp_knots(interior, density, 0.5, gains)
    np.testing.assert_array_equal(out[0], interior)  # gain 0: the knots themselves
    near = (np.abs(out - 0.6) < 0.1).sum(axis=1)
    assert (np.diff(near) >= 0).all() and near[-1] > near[0] + 3
    assert (np.diff(out, axis=1) > 0).all() and ((out > 0) & (out < 1)).all()
    # Only the density's shape matters, not its scale.
    np.testing.assert_allclose(warp_knots(interior, 7.0 * density, 0.5, gains), out, atol=1e-14)


def test_warp_knots_is_exact_for_extreme_densities_and_read_only_input():
    knots = uniform_knots(14, 3)
    density = np.zeros(256)
    density[[0, 100, 255]] = [1.0, 2.0, 0.5]
    gains = np.array([0.0, 1.0, 5.0])
    ref = warp_knots(knots, density, 0.25, gains)
    for scale in (1e-320, 1e-300, 1e300, 1e307):  # neither underflow nor overflow
        np.testing.assert_allclose(warp_knots(knots, scale * density, 0.25, gains), ref,
                                   atol=1e-12)
    frozen = knots.copy()
    frozen.setflags(write=False)
    np.testing.assert_array_equal(warp_knots(frozen, density, 0.25, gains), ref)


def test_warp_knots_refuses_bad_input():
    knots = uniform_knots(8, 3)
    ones = np.ones(64)
    for density in (np.zeros(64), -ones, np.r_[np.inf, ones], np.r_[np.nan, ones], ones[:1]):
        with pytest.raises(ValueError, match="density"):
            warp_knots(knots, density, 0.5, 1.0)
    for widths, gains in ((0.0, 1.0), (0.5, -1.0), (0.5, np.inf)):
        with pytest.raises(ValueError, match="widths"):
            warp_knots(knots, ones, widths, gains)
    for bad in (knots[::-1], np.r_[knots, 1.2], np.r_[-0.1, knots], np.tile(knots, (2, 1))):
        with pytest.raises(ValueError, match="interior"):
            warp_knots(bad, ones, 0.5, 1.0)


def test_warp_knots_compiles_one_signature_whatever_the_inputs_flags():
    # A read-only array is another numba type: compiled inside a timed solve, not in warm_up.
    from uav_spline_env.bspline import _warp_knots

    knots = uniform_knots(14, 3)
    frozen = knots.copy()
    frozen.setflags(write=False)
    density = np.ones(64)
    warp_knots(knots, density, [0.5], [1.0])
    warp_knots(frozen, density[::-1], np.array([0.5]), (1,))
    assert len(_warp_knots.signatures) == 1

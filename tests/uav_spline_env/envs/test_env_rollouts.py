"""Rollouts: random and extreme actions, determinism, knot-map properties (hypothesis)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import IDS
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from uav_spline_env.envs.scenario_source import prepare
from uav_spline_env.envs.uav_spline import UavSplineEnv
from uav_spline_env.envs.uav_spline_place import (
    UavSplinePlaceEnv,
    action_from_knots,
    knots_from_action,
)
from uav_spline_env.scenarios import paper_like

MODES = ("knots", "control_points", "both")
_SETTINGS = settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
#: Wide floats, clipped by the env; extremes included (as float32 values: newer hypothesis
#: refuses elements a float32 array cannot hold exactly).
_ELEMENTS = st.one_of(st.floats(-3.0, 3.0, width=32),
                      st.sampled_from([-1.0, 1.0, 0.0, float(np.float32(1e30))]))


def _check_step(env, obs, reward, info) -> None:
    assert env.observation_space.contains(obs), (obs.min(), obs.max())
    assert np.isfinite(obs).all()
    assert isinstance(reward, float) and math.isfinite(reward)
    assert math.isfinite(info["J"]) and info["J"] > 0


@pytest.fixture(scope="module")
def envs() -> dict[str, UavSplineEnv]:
    return {
        m: UavSplineEnv(action_mode=m, bank_size=2, horizon=30, info_metrics="never") for m in MODES
    }


@pytest.mark.parametrize("mode", MODES)
def test_random_and_extreme_rollouts(envs, mode: str) -> None:
    env = envs[mode]
    env.reset(seed=11)
    rng = np.random.default_rng(0)
    shape = env.action_space.shape
    plans = [
        rng.uniform(-1, 1, (200,) + shape),
        np.ones((60,) + shape),
        -np.ones((60,) + shape),
        rng.choice([-1.0, 1.0], (200,) + shape),
        rng.normal(0, 5, (100,) + shape),
    ]
    for plan in plans:
        env.reset()
        for a in plan:
            obs, r, term, trunc, info = env.step(a.astype(np.float32))
            _check_step(env, obs, r, info)
            assert not term
            if trunc:
                env.reset()
        # The spline stays a valid clamped cubic with repaired knots.
        s = env.current_spline()
        t = s.interior_knots
        assert (np.diff(np.r_[0.0, t, 1.0]) >= env.problem.min_gap - 1e-12).all()
        np.testing.assert_array_equal(s.control_points[[0, -1]], env.problem.waypoints[[0, -1]])


@_SETTINGS
@given(data=st.data())
@pytest.mark.parametrize("mode", MODES)
def test_hypothesis_action_sequences(envs, mode: str, data) -> None:
    env = envs[mode]
    seq = data.draw(arrays(np.float32, (15,) + env.action_space.shape, elements=_ELEMENTS))
    env.reset(seed=data.draw(st.integers(0, 3)))
    for a in seq:
        obs, r, _, trunc, info = env.step(a)
        _check_step(env, obs, r, info)


@_SETTINGS
@given(a=arrays(np.float32, (11,), elements=_ELEMENTS), seed=st.integers(0, 3))
def test_hypothesis_place_actions(a, seed) -> None:
    env = _PLACE
    env.reset(seed=seed)
    obs, r, term, trunc, info = env.step(a)
    _check_step(env, obs, r, info)
    assert term and not trunc


_PLACE = UavSplinePlaceEnv(bank_size=2)


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_rollout(make_env, env_id: str) -> None:
    kwargs = {"horizon": 40} if env_id == IDS[0] else {}
    a, b = make_env(env_id, **kwargs), make_env(env_id, **kwargs)
    shape = a.action_space.shape
    rng = np.random.default_rng(5)
    acts = np.concatenate(
        [
            rng.uniform(-1, 1, (150,) + shape),
            np.ones((60,) + shape),
            -np.ones((60,) + shape),
            rng.uniform(-1, 1, (60,) + shape),
        ]
    )
    oa, _ = a.reset(seed=123)
    ob, _ = b.reset(seed=123)
    np.testing.assert_array_equal(oa, ob)
    for act in acts.astype(np.float32):
        ra_ = a.step(act)
        rb_ = b.step(act)
        np.testing.assert_array_equal(ra_[0], rb_[0])
        assert ra_[1:4] == rb_[1:4]
        assert ra_[4]["J"] == rb_[4]["J"]
        if ra_[2] or ra_[3]:
            oa, ia = a.reset()  # no seed: the env's generator draws the next scenario
            ob, ib = b.reset()
            np.testing.assert_array_equal(oa, ob)
            assert ia["scenario"] == ib["scenario"]


@pytest.mark.parametrize("env_id", IDS)
def test_step_refuses_a_batch_of_actions(make_env, env_id: str) -> None:
    env = make_env(env_id, bank_size=1)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((3,) + env.action_space.shape, dtype=np.float32))


def test_different_seeds_draw_the_bank(make_env) -> None:
    env = make_env(IDS[0], bank_size=2)
    names = {env.reset(seed=s)[1]["scenario"] for s in range(12)}
    assert len(names) == 2


def test_knot_moves_stay_between_neighbours() -> None:
    env = UavSplineEnv(bank_size=1, knot_step_fraction=0.5, info_metrics="never")
    env.reset(seed=0)
    t0 = env.current_spline().interior_knots.copy()
    a = np.zeros(10, dtype=np.float32)
    a[4] = 1.0
    env.step(a)
    t1 = env.current_spline().interior_knots
    assert t1[4] == pytest.approx(t0[4] + 0.5 * (t0[5] - t0[4]))
    np.testing.assert_array_equal(np.delete(t1, 4), np.delete(t0, 4))


def test_control_point_offsets_bounded() -> None:
    env = UavSplineEnv(
        bank_size=1,
        action_mode="control_points",
        max_offset_step_m=10.0,
        max_offset_m=25.0,
        info_metrics="never",
    )
    env.reset(seed=0)
    c0 = env.current_spline().control_points.copy()
    env.step(np.ones(36, dtype=np.float32))
    np.testing.assert_allclose(env.current_spline().control_points[1:-1] - c0[1:-1], 10.0)
    for _ in range(4):
        env.step(np.ones(36, dtype=np.float32))
    c = env.current_spline().control_points
    np.testing.assert_allclose(c[1:-1] - c0[1:-1], 25.0)
    np.testing.assert_array_equal(c[[0, -1]], c0[[0, -1]])


@pytest.fixture(scope="module")
def problem():
    return prepare(paper_like(1001)).problem


@settings(max_examples=200, deadline=None, derandomize=True)
@given(a=arrays(np.float64, (11,), elements=st.floats(-1e6, 1e6)), alpha=st.floats(0.05, 5.0))
def test_knots_from_action_always_valid(problem, a, alpha) -> None:
    t = knots_from_action(problem, a, alpha)
    assert t.shape == (10,)
    gaps = np.diff(np.r_[0.0, t, 1.0])
    assert (gaps >= problem.min_gap - 1e-12).all()
    c = problem.fit(t)
    assert np.isfinite(c).all()


def test_knots_from_action_refuses_values_that_are_no_real_numbers(problem) -> None:
    a = np.zeros(problem.n_interior + 1)
    for bad in (a + 1j, a.astype(str)):  # a complex part was dropped with a warning only
        with pytest.raises(ValueError, match="action must hold real numbers"):
            knots_from_action(problem, bad)


def test_knots_from_action_zero_and_batch(problem) -> None:
    chord = problem.chord_knots()
    np.testing.assert_array_equal(knots_from_action(problem, np.zeros(11)), chord)
    batch = knots_from_action(
        problem, np.stack([np.zeros(11), np.ones(11), -np.ones(11), np.linspace(-1, 1, 11)])
    )
    assert batch.shape == (4, 10)
    np.testing.assert_array_equal(batch[0], chord)
    np.testing.assert_allclose(batch[1], chord, atol=1e-12)  # equal scaling renormalises away
    lin = knots_from_action(problem, np.linspace(-1, 1, 11))
    np.testing.assert_array_equal(batch[3], lin)
    with pytest.raises(ValueError, match=r"action\[2\]"):
        knots_from_action(problem, np.r_[0, 0, np.nan, np.zeros(8)])
    with pytest.raises(ValueError, match="shape"):
        knots_from_action(problem, np.zeros(10))


@settings(max_examples=100, deadline=None, derandomize=True)
@given(a=arrays(np.float64, (11,), elements=st.floats(-0.4, 0.4)), alpha=st.floats(0.5, 3.0))
def test_action_from_knots_inverts_the_action_map(problem, a, alpha) -> None:
    t = knots_from_action(problem, a, alpha)
    back = action_from_knots(problem, t, alpha)
    # Up to the free constant, and exactly where repair left the knots alone.
    assert abs(back.max() + back.min()) < 1e-9
    np.testing.assert_allclose(knots_from_action(problem, back, alpha), t, atol=1e-12)
    if (np.diff(np.r_[0.0, t, 1.0]) > problem.min_gap + 1e-9).all():
        np.testing.assert_allclose(back - back.mean(), a - a.mean(), atol=1e-9)


def test_action_from_knots_batch_and_errors(problem) -> None:
    chord = problem.chord_knots()
    np.testing.assert_allclose(action_from_knots(problem, np.stack([chord, chord])), 0.0,
                               atol=1e-12)
    with pytest.raises(ValueError, match="increasing"):
        action_from_knots(problem, chord[::-1])
    with pytest.raises(ValueError, match="shape"):
        action_from_knots(problem, chord[:-1])

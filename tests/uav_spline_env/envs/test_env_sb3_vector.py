"""stable-baselines3 (SubprocVecEnv, PPO) and the native vector env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from conftest import IDS, SMALL

from uav_spline_env.envs.uav_spline import UavSplineEnv
from uav_spline_env.envs.vector import UavSplineVectorEnv, to_sb3
from uav_spline_env.scenarios import paper_like


@pytest.mark.parametrize("env_id", IDS)
def test_subproc_vec_env_two_workers(env_id: str) -> None:
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = make_vec_env(env_id, n_envs=2, seed=0, vec_env_cls=SubprocVecEnv, env_kwargs=SMALL)
    try:
        obs = venv.reset()
        assert obs.shape == (2,) + venv.observation_space.shape
        for _ in range(3):
            obs, rew, done, infos = venv.step(
                np.stack([venv.action_space.sample() for _ in range(2)])
            )
            assert np.isfinite(obs).all() and np.isfinite(rew).all()
            assert all("J" in i for i in infos)
    finally:
        venv.close()


@pytest.mark.parametrize("env_id", IDS)
def test_ppo_learn_smoke(env_id: str) -> None:
    from stable_baselines3 import PPO

    env = gym.make(env_id, **SMALL)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=128)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action)
    env.close()


def test_make_vec_uses_vector_entry_point() -> None:
    venv = gym.make_vec("uav_spline_env:UavSpline-v0", num_envs=3, **SMALL)
    assert isinstance(venv.unwrapped, UavSplineVectorEnv)
    assert venv.unwrapped.horizon == 50
    obs, info = venv.reset(seed=0)
    assert obs.shape == (3, 115) and venv.observation_space.contains(obs)
    venv.close()
    venv.close()
    # The single env's horizon argument works through make_vec as well.
    venv = gym.make_vec("uav_spline_env:UavSpline-v0", num_envs=2, horizon=3, **SMALL)
    venv.reset(seed=0)
    for t in range(3):
        _, _, _, trunc, _ = venv.step(np.zeros(venv.action_space.shape, np.float32))
        assert trunc.all() == (t == 2)
    venv.close()


@pytest.mark.parametrize("mode", ["knots", "control_points", "both"])
def test_vector_env_matches_single_envs(mode: str) -> None:
    sc = paper_like(1002)
    N, H = 3, 6
    venv = UavSplineVectorEnv(
        N, scenarios=[sc], action_mode=mode, max_episode_steps=H, reward_mode="improvement"
    )
    singles = [
        UavSplineEnv(
            scenarios=[sc],
            action_mode=mode,
            horizon=H,
            info_metrics="never",
            reward_mode="improvement",
        )
        for _ in range(N)
    ]
    vo, _ = venv.reset(seed=0)
    so = np.stack([e.reset(seed=0)[0] for e in singles])
    np.testing.assert_array_equal(vo, so)
    rng = np.random.default_rng(0)
    for t in range(H):
        acts = rng.uniform(-1.2, 1.2, (N,) + venv.single_action_space.shape)
        vo, vr, vterm, vtrunc, vinfo = venv.step(acts)
        outs = [e.step(a) for e, a in zip(singles, acts, strict=True)]
        final = np.stack([o[0] for o in outs])
        got = vinfo["final_obs"] if t == H - 1 else vo
        info = vinfo["final_info"] if t == H - 1 else vinfo
        # Batched and single-spline evaluation agree to rounding.
        np.testing.assert_allclose(got, final, atol=2e-5)
        np.testing.assert_allclose(vr, [o[1] for o in outs], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(info["J"], [o[4]["J"] for o in outs], rtol=1e-9)
        assert not vterm.any()
        assert (vtrunc == (t == H - 1)).all()
        assert venv.observation_space.contains(vo)
    # Same-step autoreset: the returned observation and info start the next episode.
    assert (vo[:, venv.obs_layout["global"]][:, -1] == 0).all()
    np.testing.assert_array_equal(vinfo["J"], vinfo["J0"])


def test_vector_env_nan_action_names_index() -> None:
    venv = UavSplineVectorEnv(2, **SMALL)
    venv.reset(seed=0)
    a = np.zeros((2, 10))
    a[1, 7] = np.inf
    with pytest.raises(ValueError, match=r"actions\[1\]\[7\]"):
        venv.step(a)


def test_vector_env_refuses_a_batch_of_another_shape() -> None:
    venv = UavSplineVectorEnv(4, **SMALL)
    venv.reset(seed=0)
    # The same number of entries, transposed or flat: rows would go to the wrong envs.
    for shape in [(10, 4), (40,)]:
        with pytest.raises(ValueError, match=r"shape \(4, 10\)"):
            venv.step(np.zeros(shape))


def test_sb3_adapter_passes_reset_options_and_infos() -> None:
    venv = to_sb3(UavSplineVectorEnv(2, bank_size=4))
    venv.set_options({"index": 3})
    venv.reset()
    assert venv.venv.entry.name == venv.venv.source[3].name
    assert all(i["J"] == i["J0"] > 0 and "obstacle" in i["terms"] for i in venv.reset_infos)
    venv.reset()  # options are used once, as SB3's own vec envs do
    for options in ([{"index": 0}, {"index": 1}], [{"index": 3}, {}]):
        venv.set_options(options)
        with pytest.raises(ValueError, match="same options"):
            venv.reset()
        venv.reset()  # the refused options are dropped
    venv.close()


def test_sb3_adapter_ppo_smoke() -> None:
    from stable_baselines3 import PPO

    venv = to_sb3(UavSplineVectorEnv(4, max_episode_steps=8, **SMALL))
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (4, 115)
    for _ in range(8):
        obs, rew, dones, infos = venv.step(np.zeros((4, 10), dtype=np.float32))
    assert dones.all() and all("terminal_observation" in i for i in infos)
    assert all(i["TimeLimit.truncated"] for i in infos)
    PPO("MlpPolicy", venv, n_steps=16, batch_size=64, n_epochs=1, seed=0, device="cpu").learn(64)
    venv.close()

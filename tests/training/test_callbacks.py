"""Training callbacks: bank cycling, one kept replay buffer, and a resumed evaluation history."""

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import EvalCallback

from training.callbacks import (
    Checkpoints,
    CycleBank,
    evaluation_episodes,
    prune_replay_buffers,
    replay_buffer_path,
    restore_evaluations,
)


class _BankEnv(gymnasium.Env):
    """Records the options of each reset; its scenario bank is ``source``."""

    observation_space = spaces.Box(-1.0, 1.0, (1,))
    action_space = spaces.Discrete(2)

    def __init__(self, size: int) -> None:
        self.source = [f"scenario-{i}" for i in range(size)]
        self.resets: list[tuple[int | None, dict]] = []

    def reset(self, *, seed=None, options=None):
        self.resets.append((seed, dict(options or {})))
        return np.zeros(1, dtype=np.float32), {}

    def step(self, action):
        return np.zeros(1, dtype=np.float32), 0.0, True, False, {}


def _write_history(path, timesteps, results, ep_lengths=None):
    results = np.asarray(results, dtype=float)
    if ep_lengths is None:
        ep_lengths = np.full(results.shape, 5)
    np.savez(path, timesteps=np.asarray(timesteps), results=results, ep_lengths=ep_lengths)


def test_cycle_bank_visits_the_bank_in_order():
    inner = _BankEnv(3)
    env = CycleBank(inner)
    for _ in range(7):
        env.reset()
    assert [o["index"] for _, o in inner.resets] == [0, 1, 2, 0, 1, 2, 0]


def test_cycle_bank_passes_seed_and_options_on():
    inner = _BankEnv(4)
    env = CycleBank(inner)
    env.reset(seed=11, options={"difficulty": 2})
    env.reset(options={"index": 3})  # an explicit index wins for this reset
    env.reset()
    assert inner.resets == [(11, {"index": 0, "difficulty": 2}), (None, {"index": 3}),
                            (None, {"index": 2})]


def test_replay_buffer_path_is_beside_the_model(tmp_path):
    path = replay_buffer_path(tmp_path / "ckpt" / "model.zip", 1200)
    assert path == tmp_path / "ckpt" / "model_replay_buffer_1200_steps.pkl"


def test_pruning_keeps_only_the_named_replay_buffer(tmp_path):
    names = ["model_replay_buffer_100_steps.pkl", "model_replay_buffer_200_steps.pkl",
             "model_replay_buffer_1000_steps.pkl", "model_200_steps.zip",
             "model_vecnormalize_200_steps.pkl", "other_replay_buffer_100_steps.pkl"]
    for name in names:
        (tmp_path / name).write_bytes(b"x")
    prune_replay_buffers(tmp_path, 200)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        n for n in names if n not in ("model_replay_buffer_100_steps.pkl",
                                      "model_replay_buffer_1000_steps.pkl"))
    prune_replay_buffers(tmp_path, 300)  # nothing of that step: every buffer goes
    assert not list(tmp_path.glob("model_replay_buffer_*"))
    prune_replay_buffers(tmp_path / "missing", 1)  # no folder, nothing to do


@pytest.mark.parametrize("save_buffer", [True, False])
def test_checkpoints_keep_every_model_and_the_newest_buffer(tmp_path, save_buffer):
    stale = replay_buffer_path(tmp_path / "model.zip", 5)
    stale.write_bytes(b"old")
    model = DQN("MlpPolicy", gymnasium.make("CartPole-v1"), buffer_size=64,
                learning_starts=10_000, policy_kwargs={"net_arch": [8]}, device="cpu", seed=0)
    model.learn(30, callback=Checkpoints(10, str(tmp_path), name_prefix="model",
                                         save_replay_buffer=save_buffer))
    assert {p.name for p in tmp_path.glob("model_*_steps.zip")} == {
        f"model_{s}_steps.zip" for s in (10, 20, 30)}
    buffers = sorted(p.name for p in tmp_path.glob("model_replay_buffer_*"))
    if not save_buffer:
        assert buffers == [stale.name]  # not saving buffers: nothing is pruned
        return
    newest = replay_buffer_path(tmp_path / "model.zip", 30)
    assert buffers == [newest.name]
    fresh = DQN("MlpPolicy", gymnasium.make("CartPole-v1"), buffer_size=64,
                policy_kwargs={"net_arch": [8]}, device="cpu")
    fresh.load_replay_buffer(newest)
    # The newest: SB3 saves at step 30 before storing that step's transition.
    assert fresh.replay_buffer.size() == 29


def test_episodes_per_evaluation(tmp_path):
    path = tmp_path / "evaluations.npz"
    assert evaluation_episodes(path) is None  # no history
    _write_history(path, [100, 200], np.zeros((2, 7)))
    assert evaluation_episodes(path) == 7
    np.savez(path, timesteps=[100], results=np.zeros(3), ep_lengths=np.zeros(3))
    assert evaluation_episodes(path) is None  # not one row per evaluation


@pytest.mark.parametrize("damage", ["garbage", "truncated", "missing-key"])
def test_a_damaged_history_counts_as_none(tmp_path, damage):
    path = tmp_path / "evaluations.npz"
    _write_history(path, [100, 200], np.zeros((2, 3)))
    if damage == "garbage":
        path.write_bytes(b"not an archive")
    elif damage == "truncated":
        path.write_bytes(path.read_bytes()[:100])
    else:
        np.savez(path, timesteps=[100], results=np.zeros((1, 3)))
    assert evaluation_episodes(path) is None
    callback = EvalCallback(gymnasium.make("CartPole-v1"))
    restore_evaluations(callback, path, 10_000)  # starts afresh
    assert callback.evaluations_results == [] and callback.best_mean_reward == -np.inf


def test_a_resumed_run_gets_the_history_up_to_its_step(tmp_path):
    path = tmp_path / "evaluations.npz"
    results = [[-5.0, -3.0], [-1.0, -2.0], [-4.0, -4.0], [9.0, 9.0]]
    _write_history(path, [100, 200, 300, 400], results, [[5, 6], [7, 8], [9, 10], [11, 12]])
    callback = EvalCallback(gymnasium.make("CartPole-v1"))
    restore_evaluations(callback, path, 300)
    assert callback.evaluations_timesteps == [100, 200, 300]
    assert callback.evaluations_results == results[:3]
    assert callback.evaluations_length == [[5, 6], [7, 8], [9, 10]]
    assert callback.best_mean_reward == pytest.approx(-1.5)  # not the later 9.0
    assert all(type(t) is int for t in callback.evaluations_timesteps)

    early = EvalCallback(gymnasium.make("CartPole-v1"))
    restore_evaluations(early, path, 50)  # before the first evaluation
    assert early.evaluations_timesteps == [] and early.best_mean_reward == -np.inf

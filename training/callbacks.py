"""What makes a training run resumable and its evaluations comparable: a bank-cycling wrapper
for the evaluation env, checkpoints that keep one replay buffer, and the evaluation history
handed to a resumed run."""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback

__all__ = [
    "Checkpoints",
    "CycleBank",
    "evaluation_episodes",
    "prune_replay_buffers",
    "replay_buffer_path",
    "restore_evaluations",
]


class CycleBank(gymnasium.Wrapper):
    """Episodes go through the env's scenario bank in order (``reset(options={"index": i})``).

    An evaluation of ``n`` episodes on a bank of ``n`` scenarios then sees every scenario
    once: ``evaluate_policy`` resets ``n + 1`` times, and any ``n`` consecutive indices cover
    the bank. Random draws would cover about two thirds of it, a different subset each time.
    """

    def __init__(self, env: gymnasium.Env) -> None:
        super().__init__(env)
        self._next = 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        index = self._next % len(self.env.unwrapped.source)
        self._next += 1
        return self.env.reset(seed=seed, options={"index": index, **(options or {})})


def replay_buffer_path(model_path: Path, steps: int) -> Path:
    """Where the checkpoint of ``steps`` beside ``model_path`` keeps its replay buffer."""
    return model_path.with_name(f"model_replay_buffer_{steps}_steps.pkl")


def prune_replay_buffers(folder: Path, keep_steps: int) -> None:
    """Delete every checkpoint's replay buffer but that of ``keep_steps`` (each holds the
    whole buffer: 100+ MB for SAC's defaults)."""
    keep = replay_buffer_path(folder / "model.zip", keep_steps)
    for f in folder.glob("model_replay_buffer_*_steps.pkl"):
        if f != keep:
            f.unlink()


class Checkpoints(CheckpointCallback):
    """SB3's ``CheckpointCallback``, keeping only the newest replay buffer."""

    def _on_step(self) -> bool:
        result = super()._on_step()
        if self.save_replay_buffer and self.n_calls % self.save_freq == 0:
            prune_replay_buffers(Path(self.save_path), self.num_timesteps)
        return result


def _history(path: Path) -> dict[str, np.ndarray] | None:
    """``timesteps``, ``results`` and ``ep_lengths`` of an ``evaluations.npz``, or None when
    it is missing or unreadable (an interrupted save)."""
    try:
        with np.load(path) as data:
            return {k: data[k] for k in ("timesteps", "results", "ep_lengths")}
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
        return None


def evaluation_episodes(path: Path) -> int | None:
    """Episodes per evaluation in a run's ``evaluations.npz`` (None without a history)."""
    history = _history(path)
    return None if history is None or history["results"].ndim != 2 else history["results"].shape[1]


def restore_evaluations(callback: EvalCallback, path: Path, upto: int) -> None:
    """Give a resumed run's ``EvalCallback`` the history (up to ``upto`` steps) and best mean
    reward of the run it continues, so ``evaluations.npz`` grows and ``best/`` keeps the best
    model rather than the first one evaluated after the resume. A missing or damaged history
    starts afresh; the caller checks that the episodes per evaluation are the same."""
    data = _history(path)
    if data is None:
        return
    keep = data["timesteps"] <= upto
    callback.evaluations_timesteps = [int(t) for t in data["timesteps"][keep]]
    callback.evaluations_results = [list(r) for r in data["results"][keep]]
    callback.evaluations_length = [list(r) for r in data["ep_lengths"][keep]]
    if callback.evaluations_results:
        callback.best_mean_reward = max(float(np.mean(r)) for r in callback.evaluations_results)

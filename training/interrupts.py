"""Signals for long runs: SIGTERM handled like Ctrl-C; SIGINT kept from worker processes."""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import gymnasium as gym
    from stable_baselines3.common.vec_env import VecEnv

__all__ = ["ignore_stop_signals", "sigint_ignored", "sigterm_as_interrupt", "stop_workers"]


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises ``KeyboardInterrupt`` in the main thread.

    The caller's interrupt handling (a training checkpoint, a sweep's finished runs) then
    covers ``kill`` and job schedulers as well as Ctrl-C. Outside the main thread, where
    handlers cannot be set, it does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


@contextmanager
def sigint_ignored() -> Iterator[None]:
    """Within the block, SIGINT is ignored (main thread only); the handler is restored after.

    Processes started inside inherit the ignored disposition through ``exec`` (and Python
    then installs no handler of its own), so a Ctrl-C at the terminal — which reaches the whole
    process group — is handled by the parent alone, even while a worker is still starting.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def ignore_stop_signals(env: gym.Env) -> gym.Env:
    """Make the current process (a ``SubprocVecEnv`` worker) ignore SIGINT and SIGTERM.

    Used as ``make_vec_env``'s ``wrapper_class``, so it runs in each worker as its env is
    built, and returns ``env`` unchanged. A Ctrl-C reaches the whole process group; a worker
    that died of it made the trainer's checkpoint-and-close fail with ``EOFError`` or
    ``BrokenPipeError``. The trainer handles the stop and then closes its workers.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    return env


def stop_workers(venv: VecEnv) -> None:
    """Kill the worker processes of a ``SubprocVecEnv`` (inside any wrappers) at once.

    After an interrupt, a graceful ``close()`` can deadlock: the interrupt may have come
    between two workers' replies to a step, and ``close()`` then waits for a reply that was
    already read. Does nothing for in-process vector envs; ``close()`` afterwards is a no-op.
    """
    inner = getattr(venv, "unwrapped", venv)
    processes = getattr(inner, "processes", None)
    if not processes or getattr(inner, "closed", False):
        return
    for proc in processes:
        proc.kill()  # not terminate(): the workers ignore SIGTERM (ignore_stop_signals)
    for proc in processes:
        proc.join()
    for remote in getattr(inner, "remotes", ()):
        remote.close()
    inner.closed = True

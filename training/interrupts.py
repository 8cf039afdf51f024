"""Signals for long runs: SIGTERM handled like Ctrl-C; SIGINT kept from worker processes."""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["sigint_ignored", "sigterm_as_interrupt"]


def _raise_interrupt(signum, frame):  # noqa: ARG001 - signal handler signature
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

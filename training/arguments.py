"""argparse types shared by the ``uav-spline`` subcommands: each refuses a bad value with
one line (the CLI's exit status 2)."""

from __future__ import annotations

import argparse

__all__ = ["MAX_N_CONTROL", "n_control_int", "positive_int", "seed_int"]


def _int_at_least(text: str, low: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"must be {what}, got {value}")
    return value


def positive_int(text: str) -> int:
    """argparse type: a positive integer."""
    return _int_at_least(text, 1, "positive")


def seed_int(text: str) -> int:
    """argparse type: a random seed (an integer >= 0, as numpy and Gymnasium require)."""
    return _int_at_least(text, 0, ">= 0")


#: Most control points ``--n-control`` takes (the fit's matrices grow with it).
MAX_N_CONTROL = 1000


def n_control_int(text: str) -> int:
    """argparse type: a control-point count, at most :data:`MAX_N_CONTROL` (the lower bound,
    degree + 1, is :class:`~uav_spline_env.config.SplineConfig`'s check)."""
    value = _int_at_least(text, 1, "positive")
    if value > MAX_N_CONTROL:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_N_CONTROL}, got {value}")
    return value

"""Fixtures of the env tests: small banks (each bank scenario is planned once per process)."""

from __future__ import annotations

import gymnasium as gym
import pytest

import uav_spline_env  # noqa: F401 - registers the ids

#: Small bank for the tests: two train seeds (planned once, then cached on disk).
SMALL = {"bank_size": 2}

IDS = ("uav_spline_env:UavSpline-v0", "uav_spline_env:UavSplinePlace-v0")


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "slow: env tests that take more than a few seconds")


@pytest.fixture
def make_env():
    """``make_env(id, **kwargs)``: a ``gymnasium.make`` env closed after the test."""
    made: list[gym.Env] = []

    def make(env_id: str, **kwargs) -> gym.Env:
        env = gym.make(env_id, **{**SMALL, **kwargs})
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()

"""Gymnasium environments over the shared Problem / spline / cost.

* ``UavSpline-v0`` — :class:`~uav_spline_env.envs.uav_spline.UavSplineEnv`, iterative
  refinement (move knots and/or control points, reward from J each step); its
  ``vector_entry_point`` is :class:`~uav_spline_env.envs.vector.UavSplineVectorEnv`.
* ``UavSplinePlace-v0`` — :class:`~uav_spline_env.envs.uav_spline_place.UavSplinePlaceEnv`,
  one-shot knot placement (one action places every interior knot);
  :func:`~uav_spline_env.envs.uav_spline_place.knots_from_action` is its action map and
  :func:`~uav_spline_env.envs.uav_spline_place.action_from_knots` its inverse.

Both are registered by ``import uav_spline_env`` (:func:`register_envs`). The env modules are
imported lazily, on first attribute access or by ``gymnasium.make``.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "ENV_IDS",
    "UavSplineEnv",
    "UavSplinePlaceEnv",
    "UavSplineVectorEnv",
    "action_from_knots",
    "knots_from_action",
    "register_envs",
]

#: Registered ids and their :func:`gymnasium.register` arguments.
ENV_IDS: dict[str, dict[str, Any]] = {
    "UavSpline-v0": {
        "entry_point": "uav_spline_env.envs.uav_spline:UavSplineEnv",
        "vector_entry_point": "uav_spline_env.envs.vector:UavSplineVectorEnv",
        # No max_episode_steps: the env truncates itself after its ``horizon`` kwarg, which
        # its observation counts to; a TimeLimit from the registration would ignore
        # ``gymnasium.make(id, horizon=T)``.
    },
    "UavSplinePlace-v0": {
        "entry_point": "uav_spline_env.envs.uav_spline_place:UavSplinePlaceEnv",
    },
}

_LAZY = {
    "UavSplineEnv": "uav_spline_env.envs.uav_spline",
    "UavSplinePlaceEnv": "uav_spline_env.envs.uav_spline_place",
    "action_from_knots": "uav_spline_env.envs.uav_spline_place",
    "knots_from_action": "uav_spline_env.envs.uav_spline_place",
    "UavSplineVectorEnv": "uav_spline_env.envs.vector",
}


def register_envs() -> None:
    """Register :data:`ENV_IDS` with Gymnasium; ids already in the registry are left alone."""
    import gymnasium

    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, **kwargs)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

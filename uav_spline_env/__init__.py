"""uav-spline-env: adaptive B-spline UAV path smoothing as a library and Gymnasium environments."""

__version__ = "0.1.0"

# Gymnasium 1.x loads no plugin entry points: register the envs on import (idempotent).
from uav_spline_env.envs import register_envs as _register_envs

_register_envs()

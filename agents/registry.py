"""Solvers by method name: the one registry the CLI and the comparison harness use.

Factories are imported lazily so that a solver with optional dependencies (a trained policy,
``cma``) costs nothing until it is asked for.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import import_module

from agents.solver import Solver

__all__ = ["METHODS", "available_methods", "make_solver"]

#: Method name -> ``"module:factory"``; the factory takes keyword options and returns a Solver.
METHODS: dict[str, str] = {
    "polyline": "agents.baselines:PolylineSolver",
    "uniform": "agents.baselines:UniformSolver",
    "chord": "agents.baselines:ChordSolver",
    "fitpack": "agents.baselines:FitpackSolver",
}


def available_methods() -> list[str]:
    """Registered method names, in registry order."""
    return list(METHODS)


def make_solver(name: str, **options: object) -> Solver:
    """Build the solver registered as ``name``.

    Raises
    ------
    KeyError
        For an unknown name, with the valid names in the message.
    """
    if name not in METHODS:
        raise KeyError(f"unknown method {name!r}; choose from {', '.join(METHODS)}")
    module, attr = METHODS[name].split(":")
    factory: Callable[..., Solver] = getattr(import_module(module), attr)
    return factory(**options)

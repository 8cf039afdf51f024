"""Solvers by method name: the one registry the CLI and the comparison harness use.

Factories are imported lazily so that a solver with optional dependencies (a trained policy,
``cma``) costs nothing until it is asked for. A factory whose optional requirement is missing
(no trained policy file, a package not installed) raises :class:`SolverUnavailable` with a
one-line reason; the comparison harness then leaves that method out of its default list with a
logged note, and refuses it when it is asked for by name.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import import_module

from agents.solver import Solver

__all__ = ["METHODS", "SolverUnavailable", "make_solver", "registered_methods"]

#: Method name -> ``"module:factory"``; the factory takes keyword options and returns a Solver.
METHODS: dict[str, str] = {
    "polyline": "agents.baselines:PolylineSolver",
    "uniform": "agents.baselines:UniformSolver",
    "chord": "agents.baselines:ChordSolver",
    "fitpack": "agents.baselines:FitpackSolver",
    "chord+refine": "agents.refine:ChordRefineSolver",
    "ga": "agents.ga:GASolver",
    "ga+refine": "agents.ga:GARefineSolver",
    "cmaes": "agents.search:CMAESSolver",
    "random": "agents.search:RandomSearchSolver",
    "ppo": "agents.learned:PPOSolver",
    "ppo-greedy": "agents.learned:greedy_solver",
    "ppo+refine": "agents.learned:PPORefineSolver",
    "ppo+ga": "agents.learned:PPOGASolver",
    "ppo-refine-env": "agents.learned:PPORefineEnvSolver",
}


class SolverUnavailable(RuntimeError):
    """A registered solver cannot be built here (e.g. its trained policy or package is missing).

    ``str()`` is a one-line reason. Raised by a factory (or by :func:`make_solver` when the
    factory's module cannot be imported).
    """


def registered_methods() -> list[str]:
    """Registered method names, in registry order (available here or not: see
    :class:`SolverUnavailable`)."""
    return list(METHODS)


def make_solver(name: str, **options: object) -> Solver:
    """Build the solver registered as ``name``.

    Raises
    ------
    KeyError
        For an unknown name, with the valid names in the message.
    SolverUnavailable
        When the solver's optional requirements are missing here.
    """
    if name not in METHODS:
        raise KeyError(f"unknown method {name!r}; choose from {', '.join(METHODS)}")
    module, attr = METHODS[name].split(":")
    try:
        mod = import_module(module)
    except ImportError as exc:
        raise SolverUnavailable(f"method {name!r} needs {exc.name or module}: {exc}") from exc
    factory: Callable[..., Solver] = getattr(mod, attr)
    return factory(**options)

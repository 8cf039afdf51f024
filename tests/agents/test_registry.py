"""The solver registry: names to solvers, helpful errors, lazy optional dependencies."""

import subprocess
import sys

import pytest

from agents import registry
from agents.registry import METHODS, SolverUnavailable, make_solver, registered_methods
from agents.search import RandomSearchSolver

PLAIN = ("polyline", "uniform", "chord", "fitpack", "chord+refine", "ga", "ga+refine", "cmaes",
         "random")
# Built by tests/agents/test_learned.py (each loads a trained policy: seconds).
LEARNED = ("ppo", "ppo-greedy", "ppo+refine", "ppo+ga", "ppo-refine-env")


def test_methods_are_listed_in_registry_order():
    names = registered_methods()
    assert names == list(METHODS) and set(PLAIN + LEARNED) <= set(names)
    names.append("ghost")  # a copy: the registry is unchanged
    assert "ghost" not in registered_methods()


@pytest.mark.parametrize("name", PLAIN)
def test_every_plain_method_builds_a_solver_of_that_name(name):
    solver = make_solver(name)
    assert solver.name == name and callable(solver.solve)


def test_options_reach_the_factory():
    solver = make_solver("random", evaluations=64, batch=16)
    assert solver == RandomSearchSolver(evaluations=64, batch=16)
    with pytest.raises(TypeError, match="bogus"):
        make_solver("chord", bogus=1)


@pytest.mark.parametrize("name", ["nope", "Chord", "", "chord "])
def test_unknown_name_lists_the_valid_ones(name):
    with pytest.raises(KeyError, match="unknown method") as info:
        make_solver(name)
    message = str(info.value)
    assert repr(name) in message
    assert all(m in message for m in METHODS)


def test_missing_module_is_solver_unavailable(monkeypatch):
    monkeypatch.setitem(registry.METHODS, "ghost", "agents.no_such_module:Ghost")
    with pytest.raises(SolverUnavailable, match="'ghost' needs agents.no_such_module") as info:
        make_solver("ghost")
    assert isinstance(info.value, RuntimeError)
    assert isinstance(info.value.__cause__, ImportError)
    assert "\n" not in str(info.value)


def test_missing_dependency_of_a_solver_module_is_named(monkeypatch, tmp_path):
    (tmp_path / "needs_dep_solver.py").write_text(
        "import no_such_dependency_pkg\n\ndef Solver():\n    return None\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(registry.METHODS, "dep", "needs_dep_solver:Solver")
    with pytest.raises(SolverUnavailable, match="'dep' needs no_such_dependency_pkg"):
        make_solver("dep")


def test_a_factory_saying_unavailable_is_passed_on(monkeypatch, tmp_path):
    (tmp_path / "refusing_solver.py").write_text(
        "from agents.registry import SolverUnavailable\n\n"
        "def Solver(**options):\n"
        "    raise SolverUnavailable(f'no policy file here {sorted(options)}')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(registry.METHODS, "refuser", "refusing_solver:Solver")
    with pytest.raises(SolverUnavailable, match=r"^no policy file here \['path'\]$"):
        make_solver("refuser", path="x")


def test_factories_are_imported_only_when_asked_for():
    """Importing the registry loads no solver module, and a plain solver loads no optional
    dependency (a trained policy's torch, cma)."""
    code = (
        "import sys\n"
        "from agents.registry import METHODS, make_solver\n"
        "modules = {v.split(':')[0] for v in METHODS.values()}\n"
        "assert not modules & set(sys.modules), modules & set(sys.modules)\n"
        "make_solver('chord')\n"
        "heavy = {'agents.learned', 'agents.search', 'cma', 'torch', 'stable_baselines3'}\n"
        "assert 'agents.baselines' in sys.modules and not heavy & set(sys.modules)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr

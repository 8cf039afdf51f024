"""Knot-search peers of the GA on the same chromosome and budget: CMA-ES and random search.

Both search the interior knot vector (``q`` genes in (0, 1)), score candidates with J of the
pinned least-squares fit, a whole batch per call (:meth:`Problem.cost_of_knots`), and by
default spend the GA's budget of 6,400 J evaluations.

* :class:`CMAESSolver` — CMA-ES (the ``cma`` package) started at the chord-length knots. A
  sample is repaired (sorted, minimum spacing) before scoring; CMA-ES is told
  ``J(repair(x)) * (1 + |x - repair(x)|^2 / min_gap^2)``, so samples far outside the valid set
  rank worse and the distribution stays near it.
* :class:`RandomSearchSolver` — the sanity floor: independent random perturbations of the
  chord-length knots (each gene moves by a Gaussian step scaled to its local knot spacing), the
  best one kept.
"""

from __future__ import annotations

import importlib.util
import logging
import time
from dataclasses import dataclass

import numpy as np

from agents.ga import local_spacing
from agents.registry import SolverUnavailable
from agents.solver import make_solution, seeded_rng
from uav_spline_env.problem import Problem
from uav_spline_env.solution import Solution

__all__ = ["CMAESSolver", "RandomSearchSolver"]

logger = logging.getLogger(__name__)


def _score(problem: Problem, interior: np.ndarray) -> np.ndarray:
    """J of repaired knot vectors ``(P, q) -> (P,)``, NaN mapped to inf."""
    return problem.cost_of_knots(interior)[0].ranked_total


@dataclass(frozen=True)
class CMAESSolver:
    """CMA-ES on the interior knots.

    Parameters
    ----------
    name : str
        Method name (default ``"cmaes"``).
    evaluations : int
        Budget of J evaluations (default 6,400, the GA's); the last generation that fits in
        it is the last one run. The first generation contains the chord-length knots.
    popsize : int
        Samples per generation (default 32, i.e. 200 generations).
    sigma0 : float
        Initial step size as a fraction of the uniform knot spacing ``1 / (q + 1)``; the
        per-gene scale follows the chord-length knots' local spacing (default 0.5).
    """

    name: str = "cmaes"
    evaluations: int = 6400
    popsize: int = 32
    sigma0: float = 0.5

    def __post_init__(self) -> None:
        if not 2 <= self.popsize <= self.evaluations:
            raise ValueError(f"CMAESSolver needs 2 <= popsize <= evaluations, got popsize "
                             f"{self.popsize}, evaluations {self.evaluations}")
        if importlib.util.find_spec("cma") is None:
            raise SolverUnavailable("method 'cmaes' needs the 'cma' package (pip install cma)")

    def solve(self, problem: Problem, *, seed: int = 0) -> Solution:
        import cma  # optional dependency, imported only when CMA-ES runs

        t0 = time.perf_counter()
        rng = seeded_rng(seed)  # checked first: the seed must be one even where unused
        x0 = problem.chord_knots()
        q = len(x0)
        if q == 0:  # no interior knot: nothing to search (and CMA-ES needs a dimension)
            j = float(_score(problem, x0[None])[0])
            spline = problem.spline_from_knots(x0)
            return make_solution(problem, self.name, spline, time.perf_counter() - t0, 1, seed,
                                 [j])
        spacing = local_spacing(x0)
        stds = spacing / spacing.mean()
        # cma seeds numpy's global generator; 0 would mean "from the clock".
        cma_seed = int(rng.integers(1, 2**31 - 1))
        es = cma.CMAEvolutionStrategy(
            x0, self.sigma0 / (q + 1),
            {"popsize": self.popsize, "seed": cma_seed, "CMA_stds": stds, "verbose": -9,
             "bounds": [0.0, 1.0], "tolfun": 0.0, "tolx": 0.0, "tolflatfitness": 10**9,
             "tolstagnation": 10**9},
        )
        es.inject([x0])  # the first generation contains the chord-length knots themselves
        best_x, best_j = x0, float("inf")
        used = 0
        history: list[float] = []
        gap2 = problem.min_gap**2
        while used + self.popsize <= self.evaluations and not es.stop():
            xs = np.asarray(es.ask())
            repaired = problem.repair(xs)
            J = _score(problem, repaired)
            used += len(xs)
            penalty = ((xs - repaired) ** 2).sum(axis=1) / gap2
            es.tell(list(xs), list(J * (1.0 + penalty)))
            i = int(np.argmin(J))
            if J[i] < best_j:
                best_j, best_x = float(J[i]), repaired[i]
            history.append(best_j)
        logger.debug("cmaes on %s: J %.4g -> %.4g, %d evaluations (%s)", problem.scenario.name,
                     history[0], best_j, used, es.stop() or "budget")
        spline = problem.spline_from_knots(best_x)
        elapsed = time.perf_counter() - t0
        return make_solution(problem, self.name, spline, elapsed, used, seed, history)


@dataclass(frozen=True)
class RandomSearchSolver:
    """Random perturbations of the chord-length knots; the best one is kept.

    Parameters
    ----------
    name : str
        Method name (default ``"random"``).
    evaluations : int
        Budget of J evaluations (default 6,400, the GA's), the chord-length knots included.
    batch : int
        Candidates scored per call (default 64).
    max_scale : float
        Candidate ``i`` moves every gene by ``N(0, s_i^2)`` times its local knot spacing,
        ``s_i ~ U[0.05, 1] * max_scale`` (default 1.0).
    """

    name: str = "random"
    evaluations: int = 6400
    batch: int = 64
    max_scale: float = 1.0

    def solve(self, problem: Problem, *, seed: int = 0) -> Solution:
        t0 = time.perf_counter()
        rng = seeded_rng(seed)
        base = problem.chord_knots()
        spacing = local_spacing(base)
        best_x = base
        best_j = float(_score(problem, base[None])[0])
        used = 1
        history = [best_j]
        while used < self.evaluations and len(base):  # no interior knot: nothing to search
            m = min(self.batch, self.evaluations - used)
            s = rng.uniform(0.05, 1.0, size=(m, 1)) * self.max_scale
            xs = problem.repair(base + rng.standard_normal((m, len(base))) * s * spacing)
            J = _score(problem, xs)
            used += m
            i = int(np.argmin(J))
            if J[i] < best_j:
                best_j, best_x = float(J[i]), xs[i]
            history.append(best_j)
        spline = problem.spline_from_knots(best_x)
        elapsed = time.perf_counter() - t0
        return make_solution(problem, self.name, spline, elapsed, used, seed, history)

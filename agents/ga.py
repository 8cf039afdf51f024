"""Genetic-algorithm knot search (paper sections 3.2 and 3.4).

A chromosome is the sorted interior knot vector of the spline (``q = n_control - degree - 1``
genes in (0, 1); the clamped ends are fixed). Its fitness is J of the pinned least-squares fit
on those knots, and the whole population is fitted and scored in one batched call
(:meth:`uav_spline_env.problem.Problem.cost_of_knots`). Selection, crossover and mutation are
vectorised over the population as well, so a generation costs one fitness call plus a few
small array operations.

The first generation is the chord-length knot vector, the uniform one and perturbations of the
chord-length knots. Each later generation:

1. picks parents by tournaments of ``tournament`` individuals (lowest J wins);
2. crossover: with probability ``crossover_rate`` a child takes a random contiguous segment of
   genes from its second parent (segment exchange), then it is sorted and repaired;
3. mutation: each gene moves with probability ``mutation_rate`` by a Gaussian step of
   ``mutation_scale`` times its local knot spacing, then the child is repaired again;
4. scores the ``population`` children in one call;
5. keeps the ``elite`` best parents unchanged (so the best J never increases) and the best
   ``population - elite`` children.

It stops after ``generations`` generations (the first included), after ``stall_generations``
generations without a relative improvement of ``tol``, or once the best individual is feasible
(no obstacle, airspace or dynamics penalty on the cost samples) and has improved by less than
``converged_tol`` over the last ``converged_window`` generations.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from agents.refine import (
    ESCALATION_GROWTH,
    ESCALATION_STEPS,
    RefineConfig,
    RefineResult,
    best_of,
    better,
    escalate,
    refine,
)
from agents.solver import make_solution, seeded_rng
from uav_spline_env.bspline import Spline, fit_control_points
from uav_spline_env.cost import CostResult
from uav_spline_env.problem import Problem
from uav_spline_env.solution import Solution

__all__ = [
    "GAConfig",
    "GARefineSolver",
    "GAResult",
    "GASolver",
    "curve_fitness",
    "distinct_best",
    "initial_population",
    "local_spacing",
    "refit_curve",
    "run_ga",
    "waypoint_fitness",
]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class GAConfig:
    """Settings of the knot-search GA.

    Parameters
    ----------
    population : int
        Individuals per generation (default 64).
    generations : int
        Maximum number of generations, the initial population included (default 100). Every
        generation scores ``population`` individuals, so the search uses at most
        ``population * generations`` J evaluations (6,400 by default, the budget CMA-ES and
        random search get too).
    elite : int
        Best individuals copied unchanged into the next generation (default 2); they join the
        best ``population - elite`` of the ``population`` children.
    tournament : int
        Tournament size of the parent selection (default 3).
    crossover_rate : float
        Probability that a child gets a segment of its second parent (default 0.9).
    mutation_rate : float
        Per-gene mutation probability (default 0.3).
    mutation_scale : float
        Mutation step, standard deviation as a fraction of the gene's local knot spacing (the
        mean of its two neighbouring spans; default 0.3).
    init_scale : float
        Largest perturbation of the chord-length knots in the initial population, as a
        fraction of the local spacing; individual ``i`` uses a random scale in
        ``[0.1, 1] * init_scale`` (default 0.6). Individuals 0 and 1 are the chord-length and
        the uniform knot vectors themselves (:func:`initial_population`).
    stall_generations : int
        Stop after this many generations without a relative improvement of ``tol`` (default 30).
    tol : float
        Relative improvement that counts as progress (default 1e-6).
    converged_window : int
        Generations over which a feasible best counts as converged (default 10).
    converged_tol : float
        Relative improvement over ``converged_window`` below which a feasible best stops the
        search (default 1e-4).
    """

    population: int = 64
    generations: int = 100
    elite: int = 2
    tournament: int = 3
    crossover_rate: float = 0.9
    mutation_rate: float = 0.3
    mutation_scale: float = 0.3
    init_scale: float = 0.6
    stall_generations: int = 30
    tol: float = 1e-6
    converged_window: int = 10
    converged_tol: float = 1e-4

    def __post_init__(self) -> None:
        if self.population < 2:
            raise ValueError(f"GAConfig.population must be >= 2, got {self.population}")
        if not 1 <= self.elite < self.population:
            # At least one: the best individual must survive, so the best J never increases.
            raise ValueError(f"GAConfig.elite must be in [1, population), got {self.elite}")
        if self.tournament < 1 or self.generations < 1:
            raise ValueError("GAConfig.tournament and GAConfig.generations must be >= 1")


@dataclass(frozen=True)
class GAResult:
    """Outcome of :func:`run_ga`.

    Attributes
    ----------
    best : ndarray, shape (q,)
        Best interior knot vector found (repaired).
    best_cost : float
        Its J.
    population : ndarray, shape (P, q)
        The final population, sorted by J (row 0 is ``best``).
    costs : ndarray, shape (P,)
        J of ``population``.
    history : tuple of float
        Best J of each generation, the initial population first (non-increasing).
    evaluations : int
        Number of J evaluations (individuals fitted and scored).
    generations : int
        Generations run, the initial population included.
    reason : str
        Why it stopped: ``"generations"``, ``"stalled"``, ``"converged"``, or ``"nothing to
        search"`` (no interior knots).
    """

    best: np.ndarray
    best_cost: float
    population: np.ndarray
    costs: np.ndarray
    history: tuple[float, ...]
    evaluations: int
    generations: int
    reason: str


def local_spacing(interior: np.ndarray) -> np.ndarray:
    """Mean of the two knot spans around each interior knot, ``(..., q) -> (..., q)``."""
    x = np.asarray(interior, dtype=float)
    edge = x.shape[:-1] + (1,)
    h = np.diff(np.concatenate([np.zeros(edge), x, np.ones(edge)], axis=-1), axis=-1)
    return 0.5 * (h[..., :-1] + h[..., 1:])


#: A batched fitness: repaired interior knots ``(P, q)`` -> J ``(P,)`` and feasible ``(P,)``.
Fitness = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def _judge(res: CostResult) -> tuple[np.ndarray, np.ndarray]:
    """J (NaN -> inf) and feasibility (no obstacle, airspace or dynamics penalty)."""
    total = res.ranked_total
    feasible = (res.terms["obstacle"] <= 0.0) & (res.terms["dynamics"] <= 0.0)
    return total, feasible


def waypoint_fitness(problem: Problem) -> Fitness:
    """The paper's fitness: J of the pinned least-squares fit to the raw waypoints."""

    def fitness(interior: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return _judge(problem.cost_of_knots(interior)[0])

    return fitness


def curve_fitness(problem: Problem, spline: Spline) -> Fitness:
    """Fitness for re-knotting a curve: J of the pinned least-squares fit to its samples.

    The curve (typically a refined, collision-free one) is sampled at the cost parameters
    ``problem.sample_params``; a knot vector is scored by J of the spline with those knots
    that is closest to the curve in least squares, so the search looks for knots that keep the
    curve's shape at a lower J (more regular knots, a smoother fit).
    """

    def fitness(interior: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        knots = problem.full_knots(interior)
        return _judge(problem.cost(knots, refit_curve(problem, spline, interior)))

    return fitness


def refit_curve(problem: Problem, spline: Spline, interior: np.ndarray) -> np.ndarray:
    """Pinned least-squares control points, on new knots, of a curve's samples.

    Parameters
    ----------
    problem : Problem
    spline : Spline
        The curve, sampled at ``problem.sample_params``; its end points are kept exactly.
    interior : ndarray, shape (q,) or (P, q)
        Repaired interior knots.

    Returns
    -------
    ndarray, shape (n, 3) or (P, n, 3)
    """
    u = problem.sample_params
    target = spline(u)
    target[0], target[-1] = spline.control_points[0], spline.control_points[-1]
    return fit_control_points(problem.full_knots(interior), u, target, problem.degree)


def initial_population(
    problem: Problem,
    size: int,
    scale: float,
    rng: np.random.Generator,
    base: np.ndarray | None = None,
) -> np.ndarray:
    """A first generation: a base knot vector and perturbations of it.

    By default the base is the chord-length vector (row 0) and row 1 is the uniform one, so the
    GA's best is never worse than either fixed rule. The other rows are the base plus Gaussian
    perturbations with standard deviation ``s_i * scale`` times the local knot spacing,
    ``s_i ~ U[0.1, 1]``.

    Parameters
    ----------
    problem : Problem
    size : int
    scale : float
    rng : Generator
    base : ndarray, shape (q,), optional
        Knots to perturb instead of the chord-length ones (then no uniform row).

    Returns
    -------
    ndarray, shape (size, q)
        Repaired.
    """
    if base is None:
        base = problem.chord_knots()
        fixed = np.stack([base, problem.repair(problem.uniform_knots())])[:size]
    else:
        base = problem.repair(np.asarray(base, dtype=float))
        fixed = base[None]
    q = len(base)
    m = size - len(fixed)
    s = rng.uniform(0.1, 1.0, size=(m, 1)) * scale
    pert = base + rng.standard_normal((m, q)) * s * local_spacing(base)
    return np.vstack([fixed, problem.repair(pert)])


def _offspring(
    problem: Problem,
    pop: np.ndarray,
    costs: np.ndarray,
    n_children: int,
    cfg: GAConfig,
    rng: np.random.Generator,
) -> np.ndarray:
    """Tournament selection, segment-exchange crossover, spacing-scaled mutation, repair."""
    P, q = pop.shape
    # Tournaments: the lowest-J entrant of each row of random picks wins.
    picks = rng.integers(0, P, size=(2, n_children, cfg.tournament))
    winners = np.take_along_axis(picks, costs[picks].argmin(axis=-1)[..., None], axis=-1)[..., 0]
    a, b = pop[winners[0]], pop[winners[1]]
    # Segment exchange: genes [lo, hi) come from the second parent.
    ends = np.sort(rng.integers(0, q + 1, size=(n_children, 2)), axis=1)
    genes = np.arange(q)
    seg = (genes >= ends[:, :1]) & (genes < ends[:, 1:])
    seg &= (rng.random(n_children) < cfg.crossover_rate)[:, None]
    child = np.where(seg, b, a)
    child = problem.repair(child)
    # Mutation scaled to the child's own local spacing.
    hit = rng.random((n_children, q)) < cfg.mutation_rate
    step = rng.standard_normal((n_children, q)) * cfg.mutation_scale * local_spacing(child)
    return problem.repair(child + hit * step)


def run_ga(
    problem: Problem,
    config: GAConfig | None = None,
    rng: np.random.Generator | int | None = None,
    initial: np.ndarray | None = None,
    fitness: Fitness | None = None,
) -> GAResult:
    """Search the interior knots of ``problem`` with the GA.

    Parameters
    ----------
    problem : Problem
    config : GAConfig, optional
        Defaults to ``GAConfig()``.
    rng : Generator or int, optional
        Random source, or a seed for ``np.random.default_rng``; the result is a deterministic
        function of it.
    initial : ndarray, shape (P, q), optional
        Initial population (repaired here); default :func:`initial_population`.
    fitness : callable, optional
        Batched fitness, default :func:`waypoint_fitness` (the paper's).

    Returns
    -------
    GAResult
    """
    cfg = config or GAConfig()
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    score = fitness or waypoint_fitness(problem)
    if problem.n_interior == 0:
        # No interior knot (n_control = degree + 1): the one knot vector is the answer.
        pop = np.zeros((1, 0))
        costs, _ = score(pop)
        return GAResult(best=pop[0], best_cost=float(costs[0]), population=pop, costs=costs,
                        history=(float(costs[0]),), evaluations=1, generations=1,
                        reason="nothing to search")
    if initial is None:
        pop = initial_population(problem, cfg.population, cfg.init_scale, rng)
    else:
        pop = problem.repair(np.asarray(initial, dtype=float))
    costs, feasible = score(pop)
    evaluations = len(pop)
    order = np.argsort(costs, kind="stable")
    pop, costs, feasible = pop[order], costs[order], feasible[order]
    history = [float(costs[0])]
    last_gain = 1  # generation of the last real improvement
    reason = "generations"
    keep = len(pop) - cfg.elite
    gen = 1
    for gen in range(2, cfg.generations + 1):
        children = _offspring(problem, pop, costs, len(pop), cfg, rng)
        c_costs, c_feas = score(children)
        evaluations += len(children)
        best_children = np.argsort(c_costs, kind="stable")[:keep]
        pop = np.vstack([pop[: cfg.elite], children[best_children]])
        costs = np.concatenate([costs[: cfg.elite], c_costs[best_children]])
        feasible = np.concatenate([feasible[: cfg.elite], c_feas[best_children]])
        order = np.argsort(costs, kind="stable")
        pop, costs, feasible = pop[order], costs[order], feasible[order]
        best = float(costs[0])
        if best < history[-1] - cfg.tol * abs(history[-1]):
            last_gain = gen
        history.append(min(best, history[-1]))
        if gen - last_gain >= cfg.stall_generations:
            reason = "stalled"
            break
        if feasible[0] and len(history) > cfg.converged_window:
            ref = history[-1 - cfg.converged_window]
            if ref - history[-1] <= cfg.converged_tol * abs(ref):
                reason = "converged"
                break
    logger.debug("GA on %s: J %.4g -> %.4g in %d generations (%s), %d evaluations",
                 problem.scenario.name, history[0], history[-1], gen, reason, evaluations)
    return GAResult(
        best=pop[0].copy(),
        best_cost=float(costs[0]),
        population=pop,
        costs=costs,
        history=tuple(history),
        evaluations=evaluations,
        generations=gen,
        reason=reason,
    )


@dataclass(frozen=True)
class GASolver:
    """The GA knot search alone: the best knots' pinned least-squares fit.

    Parameters
    ----------
    name : str
        Method name (default ``"ga"``).
    config : GAConfig
        GA settings (defaults documented there).
    """

    name: str = "ga"
    config: GAConfig = field(default_factory=GAConfig)

    def solve(self, problem: Problem, *, seed: int = 0) -> Solution:
        t0 = time.perf_counter()
        res = run_ga(problem, self.config, seeded_rng(seed))
        spline = problem.spline_from_knots(res.best)
        elapsed = time.perf_counter() - t0
        return make_solution(problem, self.name, spline, elapsed, res.evaluations, seed,
                             res.history)


def distinct_best(population: np.ndarray, costs: np.ndarray, k: int, min_dist: float) -> np.ndarray:
    """Indices of up to ``k`` lowest-J individuals that differ pairwise by > ``min_dist``.

    Parameters
    ----------
    population : ndarray, shape (P, q)
    costs : ndarray, shape (P,)
    k : int
    min_dist : float
        Smallest max-norm distance between two picked knot vectors.

    Returns
    -------
    ndarray of int, shape (<= k,)
        In order of increasing J.
    """
    picked: list[int] = []
    for i in np.argsort(costs, kind="stable"):
        if len(picked) == k:
            break
        if not np.isfinite(costs[i]):
            continue
        if all(np.abs(population[i] - population[j]).max(initial=0.0) > min_dist
               for j in picked):
            picked.append(int(i))
    return np.array(picked, dtype=int)


#: Default GA of the re-knotting polish: a short search around the refined curve's knots.
POLISH_GA = GAConfig(generations=30, stall_generations=10, init_scale=0.5)


@dataclass(frozen=True)
class GARefineSolver:
    """The paper's proposed method: GA knot search, then curvature-aware refinement.

    1. The GA (:func:`run_ga`, the paper's fitness) searches the knots.
    2. Its ``candidates`` best distinct knot vectors (differing by more than half the minimum
       knot gap), and the chord-length knots (``include_chord``), are fitted and refined
       (:func:`agents.refine.refine`); the best result is kept (safe first — collision-free,
       inside the airspace and without a cusp —, then lowest J).
    3. Polish, ``polish_rounds`` times: a short GA re-knots the refined curve
       (:func:`curve_fitness`: the knots whose least-squares fit to the curve has the lowest
       J), and the best re-knotted curve is refined again; kept if it is better. This
       alternates a global search over the knots with the local search over the control
       points, so the knots are chosen for the refined curve rather than for the raw track's
       fit (which collides and pulls the GA toward clustered knots).
    4. If nothing is safe, the whole search is repeated with more control points
       (:func:`agents.refine.escalation`; the returned spline then has more than
       ``problem.n_control``). If no level is safe, the levels are refined once more from
       the planner's collision-free track (:func:`agents.refine.planner_track`: a track
       given in the scenario file may run through obstacles), then from the fit to the track
       split into short pieces (:func:`agents.refine.dense_track`); see
       :func:`agents.refine.escalate`. If nothing is safe in the end, the best result is
       returned and reported as colliding.

    Parameters
    ----------
    name : str
        Method name (default ``"ga+refine"``).
    ga : GAConfig
        GA settings of step 1 (defaults: population 64, 100 generations).
    refine : RefineConfig
        Refinement settings.
    candidates : int
        GA knot vectors refined in step 2 (default 2).
    include_chord : bool
        Refine the chord-length knots too, as one more start (default True). The GA's first
        generation holds them anyway; refining them as well makes the method never worse than
        ``chord+refine`` with the same number of control points.
    polish : GAConfig
        GA settings of step 3 (default :data:`POLISH_GA`: population 64, 30 generations).
    polish_rounds : int
        Re-knot-and-refine rounds; a round that does not improve ends the polish (default 2;
        0 disables it).
    growth : float
        Control-point growth factor per escalation step (default
        :data:`~agents.refine.ESCALATION_GROWTH`, 1.5).
    max_growth : int
        Escalation steps at most (default :data:`~agents.refine.ESCALATION_STEPS`: up to
        14 -> 21 -> ... -> 162 control points, capped at the raw waypoints' count); 0 disables.
    """

    name: str = "ga+refine"
    ga: GAConfig = field(default_factory=GAConfig)
    refine: RefineConfig = field(default_factory=RefineConfig)
    candidates: int = 2
    include_chord: bool = True
    polish: GAConfig = POLISH_GA
    polish_rounds: int = 2
    growth: float = ESCALATION_GROWTH
    max_growth: int = ESCALATION_STEPS

    def _solve_at(
        self, problem: Problem, rng: np.random.Generator
    ) -> tuple[RefineResult, list[float], int]:
        """Steps 1-3 on one problem: the best result, its history and the evaluations used."""
        res = run_ga(problem, self.ga, rng)
        history = list(res.history)
        picks = distinct_best(res.population, res.costs, self.candidates, 0.5 * problem.min_gap)
        starts = [res.population[i] for i in picks]
        if self.include_chord:
            chord = problem.chord_knots()
            if all(np.abs(chord - x).max(initial=0.0) > 0.5 * problem.min_gap for x in starts):
                starts.append(chord)
        results = [refine(problem, problem.spline_from_knots(x), self.refine) for x in starts]
        evaluations = res.evaluations + len(starts) + sum(r.evaluations for r in results)
        best = best_of(results)
        history.append(best.cost)
        for _ in range(self.polish_rounds):
            base = best.spline.interior_knots
            init = initial_population(problem, self.polish.population, self.polish.init_scale,
                                      rng, base=base)
            pol = run_ga(problem, self.polish, rng, initial=init,
                         fitness=curve_fitness(problem, best.spline))
            c = refit_curve(problem, best.spline, pol.best)
            cand = refine(problem, Spline(problem.full_knots(pol.best), c, problem.degree),
                          self.refine)
            evaluations += pol.evaluations + cand.evaluations
            if not better(cand, best):
                break
            best = cand
            history.append(best.cost)
        return best, history, evaluations

    def solve(self, problem: Problem, *, seed: int = 0) -> Solution:
        t0 = time.perf_counter()
        rng = seeded_rng(seed)
        best, history, evaluations = escalate(
            problem, lambda level: self._solve_at(level, rng), self.growth, self.max_growth,
            self.name, fallback=self.refine
        )
        elapsed = time.perf_counter() - t0
        return make_solution(problem, self.name, best.spline, elapsed, evaluations, seed, history)

"""Curvature-aware control-point refinement (paper section 3.3).

With the knots fixed, the interior control points are moved by L-BFGS-B (scipy) on J, using
the exact analytic gradient :func:`uav_spline_env.cost.cost_and_gradient`; the first and last
control points stay pinned to start and goal. The refinement concentrates on the violations:

1. a *local* pass moves only the control points whose support touches a violating cost sample
   (curvature above ``kappa_max``, speed or acceleration above the limits, clearance below
   buffer + margin, or outside the airspace), at most ``local_iter`` iterations;
2. a *global* pass then moves every interior control point, at most ``max_iter`` iterations;
   if a control point ends outside the airspace box, the global pass is repeated with every
   control point bounded to the box (L-BFGS-B bounds): a B-spline lies in the convex hull of
   its control points, so the curve is then inside the airspace. (The airspace penalty of J is
   too weak to keep a curve that starts in a corner of the airspace from grazing out of it.)

If the result is still not *safe* — collision-free (clearance >= buffer), inside the
airspace and without a cusp (curvature at most ``cusp_factor`` x ``kappa_max`` everywhere),
by the exact dense check of :func:`uav_spline_env.evaluation.evaluate` — the obstacle
weight (which also weighs the airspace penalty) is multiplied by ``obstacle_boost`` and both
passes are repeated from the last result, at most ``max_retries`` times. The raised weight is
only a tool: every candidate is scored with the problem's *original* cost configuration, and
the one returned is

* the safe candidate with the lowest original J, if there is one (this may have a higher
  original J than the input when the input is not safe: a collision-free curve is preferred
  to a lower J), else
* the candidate with the lowest original J, the input included (so J never gets worse), and
  ``safe`` is reported as ``False``.
"""

from __future__ import annotations

import functools
import logging
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import Bounds, minimize
from threadpoolctl import ThreadpoolController

from agents.solver import make_solution
from uav_spline_env.bspline import Spline
from uav_spline_env.cost import cost_and_gradient, gradient_bases
from uav_spline_env.evaluation import evaluate
from uav_spline_env.planner import PlanningError, densify, raw_waypoints
from uav_spline_env.problem import Problem
from uav_spline_env.solution import Solution

__all__ = [
    "ESCALATION_GROWTH",
    "ESCALATION_STEPS",
    "Attempt",
    "ChordRefineSolver",
    "RefineConfig",
    "RefineResult",
    "best_of",
    "better",
    "dense_track",
    "escalate",
    "escalation",
    "planner_track",
    "refine",
    "violating_samples",
]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RefineConfig:
    """Settings of the refinement.

    Parameters
    ----------
    local_iter : int
        L-BFGS-B iterations of the local pass on the violating control points (default 60;
        0 skips the pass).
    max_iter : int
        L-BFGS-B iterations of the global pass on all interior control points (default 300).
    ftol : float
        L-BFGS-B relative reduction of J that stops a pass (default 1e-10).
    step_m : float
        Scale of the optimisation variables, m: they are control-point offsets divided by
        ``step_m``, so the optimiser's tolerances act on a metre-like scale (default 10).
    obstacle_boost : float
        Factor applied to the obstacle weight on each retry (default 4).
    max_retries : int
        Retries with a raised obstacle weight while the exact clearance is violated
        (default 3).
    cusp_factor : float
        A safe curve turns no tighter than ``cusp_factor`` times the UAV's ``kappa_max``
        anywhere (default 20: a 1 m radius for the default 20 m). A curve that stops and turns
        between J's samples (a cusp, a hook at an end) passes J's curvature and dynamics terms
        almost unseen; the dense check sees it, and such a curve is not safe.
    """

    local_iter: int = 60
    max_iter: int = 300
    ftol: float = 1e-10
    step_m: float = 10.0
    obstacle_boost: float = 4.0
    max_retries: int = 3
    cusp_factor: float = 20.0


@dataclass(frozen=True)
class RefineResult:
    """Outcome of :func:`refine`.

    Attributes
    ----------
    spline : Spline
        The returned curve (same knots as the input).
    cost : float
        Its J under the problem's original cost configuration.
    initial_cost : float
        J of the input spline.
    safe : bool
        ``spline`` is collision-free, inside the airspace and without a cusp (exact dense
        check, :func:`uav_spline_env.evaluation.evaluate`; ``RefineConfig.cusp_factor``).
    evaluations : int
        J (and gradient) evaluations, all passes and retries.
    retries : int
        Retries with a raised obstacle weight that were run.
    obstacle_weight : float
        Obstacle weight of the pass that produced ``spline`` (the original one for the input).
    history : tuple of float
        J of the kept candidate (safe first, then lowest J) after the input and each pass;
        the last entry is ``cost``.
    """

    spline: Spline
    cost: float
    initial_cost: float
    safe: bool
    evaluations: int
    retries: int
    obstacle_weight: float
    history: tuple[float, ...]


def _rank(safe: bool, cost: float) -> tuple[bool, float]:
    """Order of results, highest best: safe (collision-free, inside the airspace, no cusp), then
    lower J."""
    return safe, -cost


def better(a: RefineResult, b: RefineResult) -> bool:
    """Safe (collision-free, inside the airspace, no cusp) beats unsafe; then lower J."""
    return _rank(a.safe, a.cost) > _rank(b.safe, b.cost)


def best_of(results: Sequence[RefineResult]) -> RefineResult:
    """The best of ``results`` by :func:`better` (the first of equals)."""
    return max(results, key=lambda r: _rank(r.safe, r.cost))


def violating_samples(problem: Problem, knots: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Which cost samples violate a limit, shape ``(S,)`` bool.

    A sample violates when its curvature exceeds ``kappa_max``, its speed leaves
    [``v_min``, ``v_max``] or its acceleration exceeds ``a_max`` (flown at cruise speed over
    the curve's length), it lies within buffer + margin of an obstacle, or it is outside the
    airspace: where a hinge of J's dynamics or obstacle term is active. The quantities are
    J's own (:attr:`uav_spline_env.cost.CostResult.samples`), at ``problem.sample_params``.

    Parameters
    ----------
    problem : Problem
    knots : ndarray, shape (m,)
        Full knot vector.
    c : ndarray, shape (n, 3)
        Control points, m.
    """
    lim = problem.cost_config.limits
    s = problem.cost(knots, c, samples=True).samples
    speed = s["speed"][0]
    reach = problem.scenario.buffer + problem.cost_config.clearance_margin_m
    return (
        (s["kappa"][0] > lim.kappa_max_per_m)
        | (speed > lim.v_max_mps)
        | (speed < lim.v_min_mps)
        | (s["acceleration"][0] > lim.a_max_mps2)
        | (s["clearance"][0] < reach)
        | (s["bounds"][0] < 0.0)
    )


def _in_box(problem: Problem, c: np.ndarray) -> bool:
    lo, hi = problem.scenario.bounds_array.T
    return bool(np.all((c >= lo) & (c <= hi)))


@functools.cache
def _blas() -> ThreadpoolController:
    """The process's thread pools, inspected once (limiting through it costs ~20 us)."""
    return ThreadpoolController()


def _minimize(
    problem: Problem,
    knots: np.ndarray,
    mats: list[np.ndarray],
    c: np.ndarray,
    free: np.ndarray,
    max_iter: int,
    cfg: RefineConfig,
    in_box: bool = False,
) -> tuple[np.ndarray, int]:
    """L-BFGS-B on the control points ``free`` (indices into the interior ones).

    With ``in_box`` the control points are bounded to the airspace (the start is projected
    into it first), so the curve, inside the convex hull of its control points, is too.
    """
    scale = cfg.step_m
    base = c.copy()
    count = 0

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        nonlocal count
        count += 1
        trial = base.copy()
        trial[free] += scale * x.reshape(-1, 3)
        J, grad = cost_and_gradient(problem, knots, trial, mats)
        if not np.isfinite(J):
            return float("inf"), np.zeros_like(x)
        return J, scale * grad[free].ravel()

    x0 = np.zeros(3 * len(free))
    bounds = None
    if in_box:
        lo, hi = problem.scenario.bounds_array.T
        bounds = Bounds(((lo - base[free]) / scale).ravel(), ((hi - base[free]) / scale).ravel())
        x0 = np.clip(x0, bounds.lb, bounds.ub)
    # One BLAS thread: L-BFGS-B's tiny matrices gain nothing from more, and on a loaded
    # machine threaded BLAS made it up to 30x slower (the CLI limits it too; API callers).
    with _blas().limit(limits=1, user_api="blas"):
        res = minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=bounds,
                       options={"maxiter": max_iter, "ftol": cfg.ftol, "gtol": 1e-9})
    out = base.copy()
    out[free] += scale * res.x.reshape(-1, 3)
    return out, count


def refine(problem: Problem, spline: Spline, config: RefineConfig | None = None) -> RefineResult:
    """Refine the interior control points of a cubic spline with its knots fixed.

    Parameters
    ----------
    problem : Problem
    spline : Spline
        Degree ``problem.degree``; its end control points are kept exactly.
    config : RefineConfig, optional

    Returns
    -------
    RefineResult
        See the module notes for which candidate is returned.
    """
    cfg = config or RefineConfig()
    knots = np.asarray(spline.knots, dtype=float)
    c0 = np.asarray(spline.control_points, dtype=float)
    n = len(c0)
    mats = gradient_bases(problem, knots, problem.degree)
    interior = np.arange(1, n - 1)
    weights = problem.cost_config.weights

    def original_cost(c: np.ndarray) -> float:
        J = float(problem.cost(knots, c).total[0])
        return J if np.isfinite(J) else float("inf")

    cusp_curvature = cfg.cusp_factor * problem.cost_config.limits.kappa_max_per_m

    def exact_safe(c: np.ndarray) -> bool:
        m = evaluate(problem, Spline(knots, c, spline.degree)).metrics
        return bool(m.collision_free and m.inside_bounds
                    and m.max_curvature_per_m <= cusp_curvature)

    J0 = original_cost(c0)
    candidates = [(J0, exact_safe(c0), c0, weights.obstacle)]
    evaluations = 1
    c = c0
    retries = 0
    for attempt in range(cfg.max_retries + 1):
        w_obs = weights.obstacle * cfg.obstacle_boost**attempt
        prob = problem if attempt == 0 else replace(
            problem, cost_config=replace(problem.cost_config,
                                         weights=replace(weights, obstacle=w_obs)))
        if cfg.local_iter > 0:
            bad = violating_samples(prob, knots, c)
            evaluations += 1
            touch = np.abs(mats[0][bad]).sum(axis=0) > 0 if bad.any() else np.zeros(n, bool)
            local = interior[touch[1:-1]]
            if 0 < len(local) < len(interior):
                c, k = _minimize(prob, knots, mats, c, local, cfg.local_iter, cfg)
                evaluations += k
        c, k = _minimize(prob, knots, mats, c, interior, cfg.max_iter, cfg)
        evaluations += k
        if not _in_box(problem, c):
            c, k = _minimize(prob, knots, mats, c, interior, cfg.max_iter, cfg, in_box=True)
            evaluations += k
        J = original_cost(c)
        ok = exact_safe(c)
        candidates.append((J, ok, c, w_obs))
        retries = attempt
        if ok:
            break
    # The kept candidate after each attempt: safe first, then lowest J (the returned one last).
    history = []
    kept = candidates[0]
    for cand in candidates:
        if _rank(cand[1], cand[0]) > _rank(kept[1], kept[0]):
            kept = cand
        history.append(kept[0])
    J, ok, c, w_obs = kept
    if not ok:
        logger.info("refine on %s: still not safe after %d retries (J %.4g)",
                    problem.scenario.name, retries, J)
    elif J > J0:
        logger.info("refine on %s: safe result kept although J rose %.4g -> %.4g "
                    "(the input is not safe)", problem.scenario.name, J0, J)
    return RefineResult(
        spline=Spline(knots, c, spline.degree),
        cost=J,
        initial_cost=J0,
        safe=ok,
        evaluations=evaluations,
        retries=retries,
        obstacle_weight=w_obs,
        history=tuple(history),
    )


#: Control-point growth per escalation step, and the steps at most, of the solvers that
#: escalate (``ga+refine``, ``ppo+refine``): 14 -> 21 -> 32 -> 48 -> 72 -> 108 -> 162
#: control points, capped at the raw waypoints' count. A slalom of four walls with 26 m gaps
#: needs 32 with chord-length knots; one of six walls with 28 m gaps 32 for ``ga+refine``, 72
#: for ``ppo+refine``. The levels are tried only while no safe curve is found, so easier
#: scenarios never pay for them.
ESCALATION_GROWTH = 1.5
ESCALATION_STEPS = 6


def _grown(n_control: int, growth: float) -> int:
    """The next escalation level's control points: ``growth`` times more, at least one."""
    return max(int(round(n_control * growth)), n_control + 1)


def escalation(problem: Problem, growth: float, max_growth: int) -> Iterator[Problem]:
    """The problem, then copies with more control points, for solvers that escalate.

    Yields ``problem`` and then up to ``max_growth`` copies whose ``n_control`` grows by the
    factor ``growth`` each time (rounded, at least +1), capped at ``max(n_control, W)`` with
    ``W`` the number of raw waypoints; the cost configuration is unchanged. A solver moves to
    the next one only when it found no safe curve: a 14-control-point cubic cannot
    follow, say, three zig-zagging 35 m wall gaps, while 21 can.
    """
    yield problem
    n = problem.n_control
    cap = max(n, len(problem.waypoints))
    for _ in range(max_growth):
        nxt = min(_grown(n, growth), cap)
        if nxt <= n:
            return
        n = nxt
        logger.info("%s: escalating to %d control points", problem.scenario.name, n)
        yield problem.with_n_control(n)


#: One escalation level's attempt: (best result, its J history, J evaluations used).
Attempt = tuple[RefineResult, Sequence[float], int]


def escalate(
    problem: Problem,
    attempt: Callable[[Problem], Attempt],
    growth: float,
    max_growth: int,
    name: str,
    fallback: RefineConfig | None = None,
) -> Attempt:
    """Run ``attempt`` on each :func:`escalation` level until one is safe.

    With ``fallback``, when no level is safe, the levels are tried again from other starts:
    the chord-length fit, with as many control points, to the planner's collision-free track
    (:func:`planner_track`) when the track is the scenario file's own, then to the problem's
    own track split into short pieces (:func:`dense_track`); each start refined (with
    ``fallback``) on J of the problem's own track, until one is safe. The split track lets
    the levels go past the waypoint count that caps them above, and its fit follows the
    track's corners where one through few waypoints overshoots them. A track given in the
    file may run through obstacles, where no curve that follows it is safe; a safe curve that
    leaves it is preferred, as everywhere (:func:`better`). These levels go up to the same
    top count, uncapped, and planning a track counts in the solver's time: it is part of
    this method, not its input.

    Parameters
    ----------
    problem : Problem
    attempt : callable
        ``attempt(level)`` solves one level (``problem`` itself first) and returns its best
        result, that result's J history and the J evaluations it used.
    growth, max_growth : float, int
        As for :func:`escalation`.
    name : str
        Method name, for the warning when no level gives a safe curve.
    fallback : RefineConfig, optional
        Refinement of the fallback starts, from the planner's track and the split track
        (default None: no fallback).

    Returns
    -------
    (RefineResult, history, int)
        The best level's result and history (safe first, then lowest J: :func:`better`), and
        the evaluations of every level tried.
    """
    chosen: Attempt | None = None
    evaluations = 0
    for level in escalation(problem, growth, max_growth):
        res, history, used = attempt(level)
        evaluations += used
        if chosen is None or better(res, chosen[0]):
            chosen = (res, history, used)
        if res.safe:
            break
    assert chosen is not None
    top = _top_level(problem.n_control, growth, max_growth)
    sources = []
    if fallback is not None:
        if problem.scenario.waypoints is not None:
            # First, as it usually is safe where a file's track is not. (For a planned
            # track this would repeat the split track.)
            sources.append(("the planner's track", planner_track))
        sources.append(("its own track, split", dense_track))
    for source, make in sources:
        if chosen[0].safe:
            break
        track = make(problem, top)
        for level in escalation(track, growth, max_growth) if track is not None else ():
            res = refine(problem.with_n_control(level.n_control),
                         level.spline_from_knots(level.chord_knots()), fallback)
            evaluations += res.evaluations + 1
            if better(res, chosen[0]):
                chosen = (res, res.history, res.evaluations + 1)
            if res.safe:
                logger.info("%s on %s: safe from %s with %d control points", name,
                            problem.scenario.name, source, level.n_control)
                break
    if not chosen[0].safe:
        logger.warning("%s on %s: no safe (collision-free, in-bounds, cusp-free) curve found", name,
                       problem.scenario.name)
    return chosen[0], chosen[1], evaluations


def _top_level(n_control: int, growth: float, max_growth: int) -> int:
    """The control points of :func:`escalation`'s last level when no cap binds."""
    for _ in range(max_growth):
        n_control = _grown(n_control, growth)
    return n_control


def _split(problem: Problem, scenario, track: np.ndarray, n_control: int) -> Problem:
    """``problem``'s settings on ``track`` split into at least ``2 * n_control`` pieces: a
    least-squares fit with up to ``n_control`` control points then follows it closely."""
    length = float(np.linalg.norm(np.diff(track, axis=0), axis=1).sum())
    track = densify(track, max(length, 1e-9) / (2 * max(n_control, 1)))
    return Problem(scenario, track, problem.spline, problem.cost_config)


def dense_track(problem: Problem, n_control: int) -> Problem | None:
    """The problem on its own track split into at least ``2 * n_control`` pieces, or None
    when the track has that many already.

    Escalation stops at the track's waypoint count, and a fit with about as many control
    points as waypoints interpolates them, overshooting every corner (a maze's 90-degree
    turns in a corridor 1 m wider than twice the buffer); the fit to the split track follows
    the same polyline closely, up to ``n_control`` control points.
    """
    if len(problem.waypoints) - 1 >= 2 * n_control:
        return None
    return _split(problem, problem.scenario, problem.waypoints, n_control)


def planner_track(problem: Problem, n_control: int) -> Problem | None:
    """The problem on the planner's collision-free track, dense enough for ``n_control``.

    The scenario's own planned track (:func:`~uav_spline_env.planner.raw_waypoints` without
    the file's waypoints, with the default :class:`~uav_spline_env.planner.PlannerConfig`, as
    :meth:`Problem.from_scenario` plans), split into at least ``2 * n_control`` pieces. Same
    spline and cost settings. None when the planner finds no track.
    """
    scenario = replace(problem.scenario, waypoints=None)
    try:
        track = raw_waypoints(scenario)
    except PlanningError as exc:
        logger.info("%s: no planner track to fall back on (%s)", scenario.name, exc)
        return None
    return _split(problem, scenario, track, n_control)


@dataclass(frozen=True)
class ChordRefineSolver:
    """Chord-length knots, pinned least-squares fit, then :func:`refine` (the analytic pipeline).

    With ``max_growth > 0``, a refined curve that is not safe is tried again with more
    control points (:func:`escalation`; the returned spline then has more than
    ``problem.n_control``; if no level is safe, the lowest-J one is returned, as by the other
    escalating solvers). Off by default: the baseline keeps the problem's control points and
    reports a failure as such.

    Parameters
    ----------
    name : str
        Method name (default ``"chord+refine"``).
    config : RefineConfig
        Refinement settings.
    growth : float
        Control-point growth factor per escalation step (default :data:`ESCALATION_GROWTH`).
    max_growth : int
        Escalation steps at most (default 0: none; :data:`ESCALATION_STEPS` is what the
        escalating solvers use).
    """

    name: str = "chord+refine"
    config: RefineConfig = field(default_factory=RefineConfig)
    growth: float = ESCALATION_GROWTH
    max_growth: int = 0

    def solve(self, problem: Problem, *, seed: int = 0) -> Solution:
        t0 = time.perf_counter()

        def attempt(level: Problem) -> Attempt:
            res = refine(level, level.spline_from_knots(level.chord_knots()), self.config)
            return res, res.history, res.evaluations + 1

        best, history, evaluations = escalate(problem, attempt, self.growth, self.max_growth,
                                              self.name)
        elapsed = time.perf_counter() - t0
        return make_solution(problem, self.name, best.spline, elapsed, evaluations, seed,
                             history)

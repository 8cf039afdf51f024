"""``UavSplinePlace-v0``: place every interior knot of a B-spline UAV path in one action."""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from uav_spline_env.bspline import Spline, rescale_gaps
from uav_spline_env.config import CostConfig, check_number
from uav_spline_env.cost import TERMS
from uav_spline_env.envs.scenario_source import (
    GAP_FEATURES,
    N_BINS,
    PATH_FEATURES,
    SPLINE_FEATURES,
    PreparedScenario,
    ScenarioLike,
    prepare_problem,
)
from uav_spline_env.envs.uav_spline import (
    SplineEnvBase,
    block_layout,
    check_action,
    global_features,
    step_reward,
)
from uav_spline_env.evaluation import warm_up_problem
from uav_spline_env.problem import Problem

__all__ = [
    "DEFAULT_ALPHA",
    "UavSplinePlaceEnv",
    "action_from_knots",
    "knots_from_action",
    "observation",
    "observation_layout",
    "warm_up",
]

#: Default log-scale of the gap residuals: a gap can shrink or grow by up to ``e`` (before
#: renormalisation), so two gaps' ratio can change by up to ``e**2`` (about 7.4).
DEFAULT_ALPHA = 1.0
#: Largest alpha: beyond it ``exp(alpha)`` of a full action leaves the range where the
#: renormalised gaps are exact (it overflows at about 709).
MAX_ALPHA = 50.0


def _base_knots(problem: Problem, alpha: float, base_knots: np.ndarray | None) -> np.ndarray:
    """The action map's base knots (default the chord-length ones), after checking alpha."""
    if not 0 < alpha <= MAX_ALPHA:
        raise ValueError(f"alpha must be in (0, {MAX_ALPHA:g}], got {alpha!r}")
    return problem.chord_knots() if base_knots is None else np.asarray(base_knots, dtype=float)


def knots_from_action(
    problem: Problem,
    action: np.ndarray,
    alpha: float = DEFAULT_ALPHA,
    base_knots: np.ndarray | None = None,
) -> np.ndarray:
    """Interior knots from a residual action on the chord-length knots.

    Each of the ``q + 1`` gaps of the base knots (``0 < t_1 < ... < t_q < 1``) is scaled by
    ``exp(alpha * a_i)``, the gaps are renormalised to sum 1 and accumulated, and
    ``problem.repair`` enforces the minimum spacing. Every action gives a valid, strictly
    increasing vector; ``a = 0`` returns the base knots exactly.

    Parameters
    ----------
    problem : Problem
    action : array_like, shape (q + 1,) or (P, q + 1)
        One entry per knot gap; clipped to [-1, 1].
    alpha : float
        Log-scale of the residual (> 0).
    base_knots : ndarray, shape (q,), optional
        Default ``problem.chord_knots()``; pass it to save recomputing it.

    Returns
    -------
    ndarray, shape (q,) or (P, q)
        Repaired interior knots, ready for ``problem.fit`` / ``problem.cost_of_knots``.

    Raises
    ------
    ValueError
        A wrong size, or a NaN / inf entry (the message names its flat index).
    """
    base = _base_knots(problem, alpha, base_knots)
    q = problem.n_interior
    a = np.asarray(action)  # check_action refuses complex and text values by name
    if a.shape[-1:] != (q + 1,) or a.ndim > 2:
        raise ValueError(f"action must have shape ({q + 1},) or (P, {q + 1}), got {a.shape}")
    a = check_action(a, a.shape)
    if not a.any():
        return np.broadcast_to(base, a.shape[:-1] + (q,)).copy()
    scale = np.exp(alpha * a)
    knots = rescale_gaps(np.diff(base, prepend=0.0, append=1.0), scale.reshape(-1, q + 1),
                         problem.min_gap)
    return knots.reshape(a.shape[:-1] + (q,))


def action_from_knots(
    problem: Problem,
    interior: np.ndarray,
    alpha: float = DEFAULT_ALPHA,
    base_knots: np.ndarray | None = None,
) -> np.ndarray:
    """The residual action that places given interior knots: the inverse of
    :func:`knots_from_action`.

    The action map is invariant to adding a constant to every entry (the gaps are
    renormalised), so the constant is chosen to centre the entries' range on 0.
    ``knots_from_action(problem, action_from_knots(problem, t))`` returns ``t`` whenever every
    entry lies in [-1, 1] and ``t`` is repaired; larger entries mark gap ratios beyond
    ``exp(2 * alpha)`` that the action space cannot reach (the env clips them).

    Parameters
    ----------
    problem : Problem
    interior : array_like, shape (q,) or (P, q)
        Strictly increasing interior knots in (0, 1), e.g. a GA result.
    alpha : float
        Log-scale of the residual (> 0).
    base_knots : ndarray, shape (q,), optional
        Default ``problem.chord_knots()``.

    Returns
    -------
    ndarray, shape (q + 1,) or (P, q + 1)
        float64, not clipped.
    """
    base = _base_knots(problem, alpha, base_knots)
    t = np.asarray(interior, dtype=np.float64)
    if t.shape[-1:] != base.shape or t.ndim > 2:
        raise ValueError(f"knots must have shape {base.shape} or (P, {base.size}), got {t.shape}")
    gaps = np.diff(t, prepend=0.0, append=1.0, axis=-1)
    if not (gaps > 0).all():
        raise ValueError("knots must be strictly increasing inside (0, 1)")
    a = np.log(gaps / np.diff(base, prepend=0.0, append=1.0)) / alpha
    return a - 0.5 * (a.max(axis=-1, keepdims=True) + a.min(axis=-1, keepdims=True))


def observation_layout(n_interior: int, n_bins: int) -> dict[str, slice]:
    """Slices of the observation blocks (see the table in :class:`UavSplinePlaceEnv`)."""
    return block_layout({
        "knots": n_interior,
        "path": len(PATH_FEATURES) * n_bins,
        "spline": len(SPLINE_FEATURES) * n_bins,
        "gaps": len(GAP_FEATURES) * (n_interior + 1),
        "global": 1 + len(TERMS),
    })


def observation(entry: PreparedScenario, layout: dict[str, slice]) -> np.ndarray:
    """The observation of a prepared scenario, float32 in [-1, 1].

    Also what a learned knot policy sees outside the env (``agents.learned``).
    """
    obs = np.empty(max(s.stop for s in layout.values()), dtype=np.float32)
    obs[layout["knots"]] = 2.0 * entry.chord_knots - 1.0
    obs[layout["path"]] = entry.path_features.ravel()
    obs[layout["spline"]] = entry.chord_features.ravel()
    obs[layout["gaps"]] = entry.chord_gap_features.ravel()
    glob = global_features(entry.j0, entry.j0, entry.terms0)
    obs[layout["global"]] = [glob[0], *glob[2:]]  # log J/J0 is always 0 here: left out
    return np.clip(obs, -1.0, 1.0, out=obs)


@functools.cache
def warm_up() -> None:
    """Compile the observation's and the action map's numba kernels now, or load them from
    numba's cache, so that a learned solver's first solve does not time them (as
    :func:`uav_spline_env.evaluation.warm_up` does for the core). Runs once per process."""
    problem = warm_up_problem()
    entry = prepare_problem(problem)
    observation(entry, observation_layout(problem.n_interior, N_BINS))
    knots_from_action(problem, np.full((2, problem.n_interior + 1), 0.5))


class UavSplinePlaceEnv(SplineEnvBase):
    r"""
    ## Description

    One-shot knot placement for amortised, learned knot policies (Nikolaiev & Novotarskyi,
    IJISA 2025). The observation describes a scenario's raw path and its chord-length
    B-spline fit; one action places all interior knots as a residual on the chord-length knots
    (:func:`knots_from_action`), the control points follow from the pinned least-squares fit
    (``problem.fit``) and the reward is from the shared cost ``J`` (``problem.cost``). The
    episode ends after that one step. The zero action reproduces the chord-length baseline, so
    learning starts from it.

    ## Action Space

    ``Box(-1, 1, (q + 1,), float32)``, one entry per knot *gap* (``q = n_control - 4``
    interior knots, so 11 by default). Gap ``i`` of the chord knots is scaled by
    ``exp(alpha * a_i)``; the gaps are renormalised and accumulated, then ``problem.repair``
    enforces the minimum spacing, so every action is valid. Out-of-range values are clipped,
    NaN / inf raise ``ValueError`` naming the index.

    ## Observation Space

    ``Box(-1, 1, (D,), float32)``, independent of waypoint and obstacle counts; per-bin blocks
    are bin-major over ``n_bins`` (16) equal bins of the spline parameter.
    ``env.unwrapped.obs_layout`` maps each block to its slice.

    | Block    | Size     | Component (all in [-1, 1])                                       |
    |----------|----------|------------------------------------------------------------------|
    | `knots`  | q        | chord-length interior knots, ``2 u - 1``                         |
    | `path`   | 3 n_bins | raw path per bin: ``turn`` (max turning angle / pi), ``density`` |
    |          |          | (tanh(waypoints / mean - 1)), ``clearance`` (tanh((d - buffer) / |
    |          |          | 50 m))                                                           |
    | `spline` | 3 n_bins | chord fit per bin: ``curvature`` (tanh(sqrt(kappa /              |
    |          |          | kappa_limit))), ``clearance`` (tanh((min(d, b + m) - b) / m)),   |
    |          |          | ``deviation`` (tanh(max waypoint error / 3 data_scale_m))        |
    | `gaps`   | 5 (q+1)  | per chord-knot gap (the spans the action rescales), gap-major:   |
    |          |          | ``turn``, ``raw_clearance`` of the raw waypoints in it, and      |
    |          |          | ``curvature``, ``clearance``, ``deviation`` of the chord fit     |
    |          |          | there (:func:`~uav_spline_env.envs.scenario_source.gap_features`)|
    | `global` | 7        | tanh(log1p(J0) / 8), then tanh(log1p(term) / 2) of the chord fit |
    |          |          | for data, curvature, dynamics, length, knots, obstacle           |

    With the defaults ``D = 10 + 48 + 48 + 55 + 7 = 168``. The observation returned with the final
    step is the same as the reset one (the scenario does not change).

    ## Rewards

    ``J0`` is the chord fit's ``J``. `"cost"` (default): ``log(J0 / J)`` clipped to [-10, 10]
    (0 for the zero action, positive when better; a log so that scenarios whose chord fit
    collides — ``J0`` up to 1000x a good ``J`` — still rank good placements apart).
    `"linear"`: ``-min(J / J0, 10)``.

    ## Starting State

    A scenario drawn uniformly from the bank with the env's ``np_random`` (as in
    ``UavSpline-v0``), or ``reset(options={"scenario": s})`` / ``{"problem": p}`` /
    ``{"index": i}``.

    ## Episode End

    Terminates after the single step (``terminated=True``).

    ## Info

    ``J``, ``J0``, ``terms``, ``scenario``, ``knots`` (the placed interior knots). With
    ``info_metrics="final"`` (or ``"always"``) also the exact dense ``metrics`` and
    ``collision_free`` of the placed spline (:func:`~uav_spline_env.metrics.compute_metrics`,
    ~2 ms). Every step of this env is final, so the default is ``"never"``: training
    throughput would otherwise be bounded by the dense evaluation.

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> env = gym.make("uav_spline_env:UavSplinePlace-v0", bank_size=4, alpha=1.0)
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape
    (168,)

    ```

    ``render_mode``, ``split``, ``bank_size``, ``scenarios``, ``n_control``, ``cost``,
    ``n_bins`` as in ``UavSpline-v0``; ``info_metrics`` as there but default ``"never"``;
    ``reward_mode`` ``"cost"`` or ``"linear"``; ``alpha`` the residual log-scale
    (default 1.0).

    ## Version History

    * v0: Initial version.
    """

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        reward_mode: str = "cost",
        split: str = "train",
        bank_size: int = 32,
        scenarios: str | ScenarioLike | Sequence[ScenarioLike] | None = None,
        n_control: int = 14,
        cost: str | CostConfig = "default",
        n_bins: int = N_BINS,
        alpha: float = DEFAULT_ALPHA,
        info_metrics: str = "never",
    ) -> None:
        super().__init__(
            render_mode,
            split,
            bank_size,
            scenarios,
            n_control,
            cost,
            n_bins,
            reward_mode,
            info_metrics,
            reward_modes=("cost", "linear"),
        )
        self.alpha = check_number("alpha", alpha, 0.0, MAX_ALPHA)
        q, B = self.n_interior, self.n_bins
        self.action_space = spaces.Box(-1.0, 1.0, (q + 1,), dtype=np.float32)
        self.obs_layout: dict[str, slice] = observation_layout(q, B)
        size = max(s.stop for s in self.obs_layout.values())
        self.observation_space = spaces.Box(-1.0, 1.0, (size,), dtype=np.float32)
        self._obs: np.ndarray | None = None
        self._knots: np.ndarray | None = None
        self._points: np.ndarray | None = None
        self._done = False
        self._last_j = 0.0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.entry = e = self._select(options)
        self._knots = e.chord_knots
        self._points = e.chord_control_points
        self._done = False
        self._last_j = e.j0
        self._obs = observation(e, self.obs_layout)
        info = self._info(dict(e.terms0), e.j0, False)
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        e = self.entry
        if e is None or self._done:
            raise ResetNeeded("call reset() before step(); episodes are one step long")
        p = e.problem
        # One placement per step: knots_from_action alone would also take a batch.
        a = check_action(action, self.action_space.shape)
        t = knots_from_action(p, a, self.alpha, base_knots=e.chord_knots)
        full = p.full_knots(t)
        c = p.fit(t)
        res = p.cost(full, c)
        j = float(res.total[0])
        if not (math.isfinite(j) and j > 0.0):
            raise RuntimeError(f"{e.name}: cost J={j!r} for knots {t}")
        self._knots, self._points, self._last_j, self._done = t, c, j, True
        reward, _ = step_reward(self.reward_mode, j, e.j0)
        terms = {name: float(res.terms[name][0]) for name in TERMS}
        info = self._info(terms, j, True)
        info["knots"] = t
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), float(reward), True, False, info

    def current_spline(self) -> Spline:
        """The chord fit after reset, the placed spline after the step."""
        if self.entry is None:
            raise ResetNeeded("call reset() before current_spline()")
        p = self.entry.problem
        return Spline(p.full_knots(self._knots), self._points, p.degree)

    @property
    def J(self) -> float:
        """Cost of the current spline."""
        return self._last_j

    def _render_title(self) -> str:
        return f"{self.entry.name}  J={self._last_j:.4g}  (J0={self.entry.j0:.4g})"

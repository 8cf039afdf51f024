"""``UavSpline-v0``: refine a B-spline UAV path step by step (move knots / control points)."""

from __future__ import annotations

import logging
import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from uav_spline_env.bspline import Spline, evaluate_batch
from uav_spline_env.config import CostConfig, SplineConfig, check_integer, check_number
from uav_spline_env.cost import TERMS
from uav_spline_env.envs.scenario_source import (
    N_BINS,
    PATH_FEATURES,
    SPLINE_FEATURES,
    PreparedScenario,
    ScenarioLike,
    ScenarioSource,
    cost_config_from,
    prepare_problem,
)
from uav_spline_env.metrics import compute_metrics
from uav_spline_env.problem import Problem

__all__ = [
    "ACTION_MODES",
    "DEFAULT_HORIZON",
    "INFO_METRICS",
    "REWARD_CLIP",
    "REWARD_MODES",
    "SplineEnvBase",
    "UavSplineEnv",
    "block_layout",
    "check_action",
    "global_features",
    "log_cost_ratio",
    "render_frame",
    "step_reward",
]

logger = logging.getLogger(__name__)

ACTION_MODES = ("knots", "control_points", "both")
REWARD_MODES = ("cost", "improvement", "linear")
INFO_METRICS = ("final", "always", "never")

#: ``cost`` rewards are ``log(J0 / J)`` clipped to ``[-REWARD_CLIP, REWARD_CLIP]``.
REWARD_CLIP = 10.0
#: Default episode length (the ``horizon`` kwarg).
DEFAULT_HORIZON = 50
#: Upper limits of the envs' sizes and steps: far beyond use, short of exhausting memory or
#: overflowing a float (an offset's limit is the scenario files' coordinate limit).
MAX_CONTROL_POINTS = 1000
MAX_HORIZON = 1_000_000
MAX_OFFSET_M = 1e7
#: Curve samples drawn by ``render``.
_RENDER_SAMPLES = 400


def log_cost_ratio(j: float | np.ndarray, j0: float) -> float | np.ndarray:
    """``log(j0 / j)`` clipped to ``[-REWARD_CLIP, REWARD_CLIP]``: 0 at the chord fit.

    ``j`` is a float (the result is a float) or an array, one entry per env.
    """
    if isinstance(j, float):  # the single env's hot path: math is ~5x faster on a float
        return min(max(math.log(j0 / j), -REWARD_CLIP), REWARD_CLIP)
    return np.clip(np.log(j0 / j), -REWARD_CLIP, REWARD_CLIP)


def step_reward(
    mode: str, j: float | np.ndarray, j0: float, last_c: float | np.ndarray = 0.0
) -> tuple[float | np.ndarray, float | np.ndarray]:
    """The reward of a step that reaches cost ``j``, and the new ``log(J0 / J)``.

    Parameters
    ----------
    mode : {"cost", "improvement", "linear"}
        ``log(J0 / J)``; its change since the last step (``last_c``); ``-J / J0``. Each
        clipped to ``REWARD_CLIP``.
    j : float or ndarray, shape (N,)
        Cost after the step.
    j0 : float
        Cost of the chord fit the episode started from.
    last_c : float or ndarray, shape (N,)
        ``log(J0 / J)`` before the step.

    Returns
    -------
    reward, c : float or ndarray, shape (N,)
    """
    c = log_cost_ratio(j, j0)
    if mode == "cost":
        return c, c
    if mode == "improvement":
        return c - last_c, c
    return (-min(j / j0, REWARD_CLIP) if isinstance(j, float)
            else -np.minimum(j / j0, REWARD_CLIP)), c


def global_features(
    j0: float, j: float | np.ndarray, terms: dict[str, Any], extra: Sequence[float] = ()
) -> list[float] | np.ndarray:
    """``[log J0, log J/J0, terms..., *extra]`` squashed into [-1, 1] (see the class docs).

    Parameters
    ----------
    j0 : float
    j : float or ndarray, shape (N,)
    terms : dict of str to float or ndarray, shape (N,)
        J's terms, keyed by :data:`~uav_spline_env.cost.TERMS`.
    extra : sequence of float
        Appended as they are (shared by every env of a batch).

    Returns
    -------
    list of float, or ndarray, shape (N, 2 + len(TERMS) + len(extra))
        A list for a float ``j`` (what an observation slice takes fastest).
    """
    xp = math if isinstance(j, float) else np  # math is ~4x faster on the single env's floats
    cols = [math.tanh(math.log1p(j0) / 8.0), xp.tanh(xp.log(j / j0) / 5.0)]
    cols += [xp.tanh(0.5 * xp.log1p(terms[t])) for t in TERMS]
    cols += list(extra)
    if xp is math:
        return cols
    out = np.empty((len(j), len(cols)))
    for i, col in enumerate(cols):  # column by column: column_stack costs twice as much
        out[:, i] = col
    return out


def block_layout(sizes: dict[str, int]) -> dict[str, slice]:
    """Consecutive slices of an observation's blocks, in the order of ``sizes``."""
    layout, start = {}, 0
    for name, size in sizes.items():
        layout[name] = slice(start, start + size)
        start += size
    return layout


def render_frame(problem: Problem, spline: Spline, title: str) -> np.ndarray:
    """A uint8 frame ``(H, W, 3)`` of ``spline`` over the scenario: top and side view."""
    from uav_spline_env.plotting import figure_to_rgb, plot_scenario

    u = np.linspace(0.0, 1.0, _RENDER_SAMPLES)
    pts = evaluate_batch(spline.knots, spline.control_points, u, spline.degree, 0)[0]
    fig = plot_scenario(problem.scenario, paths={"spline": pts}, raw=problem.waypoints,
                        title=title)
    return figure_to_rgb(fig)


def check_action(action: Any, shape: tuple[int, ...], name: str = "action") -> np.ndarray:
    """The action as float64 of ``shape``, clipped to [-1, 1]; NaN / inf raise ``ValueError``.

    Any other shape raises ``ValueError`` (a transposed batch of the same size would send
    actions to the wrong envs), except a batch of one, ``(1, *shape)``, as a policy returns
    it. ``name`` is what the message calls it (``"actions"`` for a batch, ``shape (N, A)``).
    """
    a = np.asarray(action)
    if a.dtype.kind not in "iuf":  # a complex part would be dropped, a string fail unnamed
        raise ValueError(f"{name} must hold real numbers, got {a.dtype} values")
    a = a.astype(np.float64, copy=False)
    if a.shape != shape:
        if a.shape != (1, *shape):
            raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
        a = a[0]
    if not np.isfinite(a).all():
        at = np.unravel_index(int(np.flatnonzero(~np.isfinite(a.ravel()))[0]), shape)
        where = "".join(f"[{int(i)}]" for i in at)
        raise ValueError(f"{name}{where} is {a[at]!r}: actions must be finite")
    out = np.maximum(a, -1.0)  # a copy: the caller's array is left alone
    return np.minimum(out, 1.0, out=out)


class SplineEnvBase(gym.Env[np.ndarray, np.ndarray], ABC):
    """Shared plumbing of the spline envs: scenario source, episode entry, info, rendering.

    Subclasses define the spaces, ``reset`` and ``step``; see :class:`UavSplineEnv` for the
    common arguments.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 4}

    def __init__(
        self,
        render_mode: str | None,
        split: str,
        bank_size: int,
        scenarios: str | ScenarioLike | Sequence[ScenarioLike] | None,
        n_control: int,
        cost: str | CostConfig,
        n_bins: int,
        reward_mode: str,
        info_metrics: str,
        reward_modes: tuple[str, ...] = REWARD_MODES,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        if reward_mode not in reward_modes:
            raise ValueError(f"reward_mode must be one of {reward_modes}, got {reward_mode!r}")
        if info_metrics not in INFO_METRICS:
            raise ValueError(f"info_metrics must be one of {INFO_METRICS}, got {info_metrics!r}")
        # At least one interior knot; at most what the envs' observation stays small for.
        n_control = check_integer("n_control", n_control, 5, MAX_CONTROL_POINTS)
        self.render_mode = render_mode
        self.reward_mode = reward_mode
        self.info_metrics = info_metrics
        self.source = ScenarioSource(
            split,
            bank_size,
            scenarios,
            spline=SplineConfig(n_control=n_control),
            cost=cost_config_from(cost),
            n_bins=n_bins,
        )
        self.n_bins = self.source.n_bins
        self.n_control = n_control
        self.n_interior = n_control - 4  # cubic: q = n - degree - 1
        self.entry: PreparedScenario | None = None
        self._fig = None  # human-mode window

    # --- scenario selection ----------------------------------------------------------------

    def _select(self, options: dict[str, Any] | None) -> PreparedScenario:
        """The episode's scenario: ``options["scenario"]``, ``["problem"]``, ``["index"]`` or a
        draw."""
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"reset options must be a dict, got {options!r}")
        options = dict(options or {})
        given = {k: options.pop(k) for k in ("scenario", "problem", "index") if k in options}
        if options:
            raise ValueError(
                f"unknown reset option(s) {sorted(options)}; use 'scenario', 'problem', 'index'"
            )
        if len(given) > 1:
            raise ValueError(f"give one of the reset options {sorted(given)}, not several")
        if "scenario" in given:
            return self.source.prepare(given["scenario"])
        if "problem" in given:
            problem = given["problem"]
            if not isinstance(problem, Problem):
                raise ValueError(f"reset option 'problem' must be a Problem, got {problem!r}")
            if problem.n_control != self.n_control or problem.degree != 3:
                raise ValueError(
                    f"reset option 'problem' has {problem.n_control} control points of degree "
                    f"{problem.degree}, the env {self.n_control} of degree 3"
                )
            return prepare_problem(problem, self.n_bins)
        if "index" in given:
            index = check_integer("reset option 'index'", given["index"], 0,
                                  len(self.source) - 1)
            return self.source[index]
        return self.source.sample(self.np_random)

    @property
    def problem(self) -> Problem:
        """The current episode's :class:`~uav_spline_env.problem.Problem`."""
        if self.entry is None:
            raise ResetNeeded("call reset() before using the environment")
        return self.entry.problem

    # --- info ------------------------------------------------------------------------------

    def _info(self, terms: dict[str, float], j: float, final: bool) -> dict[str, Any]:
        info: dict[str, Any] = {
            "J": j,
            "J0": self.entry.j0,
            "terms": terms,
            "scenario": self.entry.name,
        }
        if self.info_metrics == "always" or (final and self.info_metrics == "final"):
            # The metrics half of evaluate(): J and its terms are already known.
            p = self.entry.problem
            metrics = compute_metrics(p.scenario, self.current_spline(), p.cost_config.limits)
            info["metrics"] = metrics.as_dict()
            info["collision_free"] = bool(metrics.collision_free)
        return info

    # --- rendering -------------------------------------------------------------------------

    @abstractmethod
    def current_spline(self) -> Spline:
        """The spline the env holds now (full knots, control points in m)."""

    def _frame(self) -> np.ndarray:
        return render_frame(self.problem, self.current_spline(), self._render_title())

    def _render_title(self) -> str:
        return self.entry.name

    def render(self) -> np.ndarray | None:
        """``"rgb_array"``: a uint8 frame (H, W, 3), top and side view; ``"human"``: show it."""
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' or 'human'"
            )
            return None
        if self.entry is None:
            raise ResetNeeded("call reset() before render()")
        frame = self._frame()
        if self.render_mode == "rgb_array":
            return frame
        import matplotlib.pyplot as plt

        if self._fig is None or not plt.fignum_exists(self._fig.number):
            self._fig = plt.figure(figsize=(frame.shape[1] / 100, frame.shape[0] / 100))
            self._ax = self._fig.add_axes((0, 0, 1, 1))
            self._ax.set_axis_off()
            self._img = self._ax.imshow(frame)
        else:
            self._img.set_data(frame)
        plt.pause(1.0 / self.metadata["render_fps"])
        return None

    def close(self) -> None:
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        for k in ("_fig", "_ax", "_img"):  # GUI handles do not travel
            state.pop(k, None)
        state["_fig"] = None
        return state


class UavSplineEnv(SplineEnvBase):
    r"""
    ## Description

    Iterative refinement of a smooth UAV path (Nikolaiev & Novotarskyi, IJISA 2025). A global
    planner's jagged, collision-free polyline through a 3D obstacle world is approximated by a
    clamped cubic B-spline with ``n_control`` control points; its quality is the shared cost
    ``J`` (:mod:`uav_spline_env.cost`: data fidelity, curvature, dynamic feasibility, length,
    knot regularity, obstacle clearance). Each episode starts from the chord-length knots and
    their pinned least-squares fit; each step perturbs the knots and/or the control points and
    the agent is rewarded for lowering ``J``. The env holds a
    :class:`~uav_spline_env.problem.Problem` and calls ``problem.repair``, ``problem.fit`` and
    ``problem.cost``; nothing about ``J`` is computed here.

    ## Action Space

    ``Box(-1, 1, (A,), float32)``; out-of-range values are clipped, NaN / inf raise
    ``ValueError`` naming the index. With ``q = n_control - 4`` interior knots (10 by default):

    | Mode               | A                 | Meaning                                        |
    |--------------------|-------------------|------------------------------------------------|
    | `"knots"` (default)| q                 | knot i moves by ``a_i * knot_step_fraction`` of|
    |                    |                   | its gap to the right (``a_i > 0``) or left     |
    |                    |                   | neighbour; then ``problem.repair`` (minimum    |
    |                    |                   | spacing) and the pinned LSQ ``problem.fit``    |
    | `"control_points"` | 3 (n_control - 2) | interior control-point offsets ``a *           |
    |                    |                   | max_offset_step_m`` (x, y, z per point) added  |
    |                    |                   | to the chord fit; ends pinned, knots fixed     |
    | `"both"`           | q + 3 (n - 2)     | knots first, then offsets added to the refit   |

    Control-point offsets accumulate over the episode and are clipped to
    ``[-max_offset_m, max_offset_m]`` per coordinate.

    ## Observation Space

    ``Box(-1, 1, (D,), float32)``, the same size for any waypoint or obstacle count: per-bin
    features resample the path along the spline parameter ``u`` into ``n_bins`` (16) equal bins,
    bin-major (all features of bin 0, then bin 1, ...). Every value is clipped into the box.
    ``env.unwrapped.obs_layout`` maps each block name to its slice.

    | Block     | Size              | Component (all in [-1, 1])                                |
    |-----------|-------------------|-----------------------------------------------------------|
    | `knots`   | q                 | current interior knots, ``2 u - 1``                       |
    | `path`    | 3 n_bins          | raw path per bin: ``turn`` (max turning angle / pi),      |
    |           |                   | ``density`` (tanh(waypoints / mean - 1)), ``clearance``   |
    |           |                   | (tanh((d - buffer) / 50 m), exact d on the polyline)      |
    | `spline`  | 3 n_bins          | current spline per bin: ``curvature`` (tanh(sqrt(max      |
    |           |                   | kappa / kappa_limit))), ``clearance`` (tanh((min(d, b + m)|
    |           |                   | - b) / m), banded exact d, b buffer, m clearance margin), |
    |           |                   | ``deviation`` (tanh(max waypoint error / 3 data_scale_m)) |
    | `global`  | 9                 | tanh(log1p(J0) / 8), tanh(log(J / J0) / 5), then          |
    |           |                   | tanh(log1p(term) / 2) for data, curvature, dynamics,      |
    |           |                   | length, knots, obstacle, then the step fraction t / T     |
    | `offsets` | 3 (n_control - 2) | only in the control-point modes: accumulated offsets /    |
    |           |                   | max_offset_m                                              |

    With the defaults ``D = 10 + 48 + 48 + 9 = 115`` (``"knots"``) or 151 (other modes).

    ## Rewards

    ``J0`` is the chord fit's ``J`` on the episode's scenario. A chord fit that collides can
    have ``J0`` 1000x a collision-free ``J``, so ``-J / J0`` would be ~0 for every good path
    and uninformative; rewards are therefore log-ratios, equally sensitive to a 10 %
    improvement at any scale:

    * `"cost"` (default): ``r_t = log(J0 / J_t)`` clipped to [-10, 10] — 0 at the chord fit,
      positive when better; ``-log(J_t / J0)`` is "−J normalised by J0" on a log scale.
    * `"improvement"`: ``r_t = c_t - c_{t-1}`` with ``c`` the `"cost"` reward (``c_0 = 0``), i.e.
      ``log(J_{t-1} / J_t)`` away from the clip: the return telescopes to the final
      ``log(J0 / J_T)``.
    * `"linear"`: ``r_t = -min(J_t / J0, 10)`` (-1 at the chord fit).

    Rewards are Python floats.

    ## Starting State

    A scenario is drawn uniformly with the env's ``np_random`` from the bank (default: the
    first ``bank_size`` ``paper_like`` seeds of the ``split``); knots are the chord-length knots
    (``problem.chord_knots()``), control points their pinned fit, offsets zero.
    ``reset(options={"scenario": s})`` uses ``s`` (a ``Scenario``, scenario dict or file path)
    for that episode, ``options={"problem": p}`` a ready :class:`~uav_spline_env.problem.Problem`
    with its own settings (same ``n_control``; not cached), ``options={"index": i}`` bank
    entry ``i``.

    ## Episode End

    Never terminates; truncates after ``horizon`` steps (default 50): another length is
    ``gymnasium.make(id, horizon=T)``. The env keeps its own time limit (the registration
    has no ``max_episode_steps``) because the observation's step fraction and the final-step
    metrics need it. A ``max_episode_steps`` passed to ``gymnasium.make`` adds a
    ``TimeLimit`` on top, which cuts episodes short without either.

    ## Info

    Every step: ``J``, ``J0``, ``terms`` (dict of the unweighted terms), ``scenario`` (name).
    With ``info_metrics="final"`` (default) the last step of an episode also carries the exact
    dense ``metrics`` (:class:`~uav_spline_env.metrics.Metrics` as a dict) and
    ``collision_free`` from :func:`~uav_spline_env.metrics.compute_metrics` (~2 ms, so not every
    step); ``"always"`` adds them to every step and reset, ``"never"`` to none.

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> env = gym.make("uav_spline_env:UavSpline-v0", action_mode="knots", bank_size=4)
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape
    (115,)

    ```

    * ``render_mode``: ``None``, ``"rgb_array"`` or ``"human"``.
    * ``action_mode``: ``"knots"`` (default), ``"control_points"``, ``"both"``.
    * ``reward_mode``: ``"cost"`` (default), ``"improvement"``, ``"linear"``.
    * ``split``: ``"train"`` (seeds 1000-8999, default) or ``"test"`` (9000-9999).
    * ``bank_size``: scenarios in the bank (default 32; each is planned on first use).
    * ``scenarios``: replaces the bank: a suite name, a folder of scenario files, or a list of
      scenarios / dicts / paths.
    * ``n_control``: control points (default 14).
    * ``cost``: cost preset name or :class:`~uav_spline_env.config.CostConfig` (default
      ``"default"``).
    * ``n_bins``: observation bins (default 16).
    * ``knot_step_fraction``: largest knot move as a fraction of the neighbouring gap
      (default 0.5, in (0, 1]).
    * ``max_offset_step_m``: largest control-point offset per step and coordinate, m (10).
    * ``max_offset_m``: largest accumulated offset per coordinate, m (200).
    * ``horizon``: episode length in steps (default 50; see Episode End).
    * ``info_metrics``: ``"final"`` (default), ``"always"``, ``"never"``.

    ## Version History

    * v0: Initial version.
    """

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        action_mode: str = "knots",
        reward_mode: str = "cost",
        split: str = "train",
        bank_size: int = 32,
        scenarios: str | ScenarioLike | Sequence[ScenarioLike] | None = None,
        n_control: int = 14,
        cost: str | CostConfig = "default",
        n_bins: int = N_BINS,
        knot_step_fraction: float = 0.5,
        max_offset_step_m: float = 10.0,
        max_offset_m: float = 200.0,
        horizon: int = DEFAULT_HORIZON,
        info_metrics: str = "final",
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
        )
        if action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {action_mode!r}")
        self.action_mode = action_mode
        self.knot_step_fraction = check_number("knot_step_fraction", knot_step_fraction, 0.0, 1.0)
        # Finite: an infinite step times a zero action is NaN.
        self.max_offset_step_m = check_number("max_offset_step_m", max_offset_step_m, 0.0,
                                              MAX_OFFSET_M)
        self.max_offset_m = check_number("max_offset_m", max_offset_m, 0.0, MAX_OFFSET_M)
        self.horizon = check_integer("horizon", horizon, 1, MAX_HORIZON)
        self._moves_knots = action_mode in ("knots", "both")
        self._moves_points = action_mode in ("control_points", "both")
        q, B = self.n_interior, self.n_bins
        n_off = 3 * (self.n_control - 2) if self._moves_points else 0
        n_act = (q if self._moves_knots else 0) + n_off
        self.action_space = spaces.Box(-1.0, 1.0, (n_act,), dtype=np.float32)
        sizes = {
            "knots": q,
            "path": len(PATH_FEATURES) * B,
            "spline": len(SPLINE_FEATURES) * B,
            "global": 3 + len(TERMS),
        }
        if n_off:
            sizes["offsets"] = n_off
        self.obs_layout: dict[str, slice] = block_layout(sizes)
        self.observation_space = spaces.Box(-1.0, 1.0, (sum(sizes.values()),), dtype=np.float32)
        self._act_shape = (n_act,)
        # Episode state.
        self._knots: np.ndarray | None = None
        self._full: np.ndarray | None = None
        self._points: np.ndarray | None = None
        self._offsets = np.zeros((self.n_control - 2, 3))
        self._t = 0
        self._last_j = 0.0
        self._last_c = 0.0

    # --- gymnasium API ---------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.entry = e = self._select(options)
        self._knots = e.chord_knots.copy()
        self._full = e.chord_full_knots
        self._points = e.chord_control_points
        self._offsets[:] = 0.0
        self._t = 0
        self._last_j = e.j0
        self._last_c = 0.0
        obs = self.observation_of(e, self._knots, e.chord_features, e.j0, e.terms0, 0,
                                  self._offsets)
        info = self._info(dict(e.terms0), e.j0, False)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        e = self.entry
        if e is None:
            raise ResetNeeded("call reset() before step()")
        if self._t >= self.horizon:  # as UavSplinePlace-v0 after its one step
            raise ResetNeeded(f"the episode ended at its horizon ({self.horizon} steps); "
                              "call reset()")
        a = check_action(action, self._act_shape)
        p = e.problem
        self._knots, self._full, self._points = self.apply_action(
            e, self._knots, self._full, self._offsets, a
        )
        res = p.cost(self._full, self._points, samples=True)
        j = float(res.total[0])
        if not (math.isfinite(j) and j > 0.0):  # the core guarantees this; fail loudly if not
            raise RuntimeError(f"{e.name}: cost J={j!r} at step {self._t}; knots={self._knots}")
        self._t += 1
        truncated = self._t >= self.horizon
        reward, self._last_c = step_reward(self.reward_mode, j, e.j0, self._last_c)
        self._last_j = j
        terms = {t: float(res.terms[t][0]) for t in TERMS}
        obs = self.observation_of(e, self._knots, e.featurizer(res)[0], j, terms, self._t,
                                  self._offsets)
        info = self._info(terms, j, truncated)
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), False, truncated, info

    # --- helpers ---------------------------------------------------------------------------

    def apply_action(
        self,
        entry: PreparedScenario,
        knots: np.ndarray,
        full: np.ndarray,
        offsets: np.ndarray,
        action: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The curve after one step, for one env or a batch of ``N`` on one scenario.

        Parameters
        ----------
        entry : PreparedScenario
        knots : ndarray, shape (q,) or (N, q)
            Interior knots before the step.
        full : ndarray, shape (q + 8,) or (N, q + 8)
            Their clamped vector (used as is when the action does not move knots).
        offsets : ndarray, shape (n_control - 2, 3) or (N, n_control - 2, 3)
            Accumulated control-point offsets, m; updated in place.
        action : ndarray, shape (A,) or (N, A)
            Already clipped to [-1, 1].

        Returns
        -------
        knots, full, control_points : ndarray
            Shapes ``(..., q)``, ``(..., q + 8)``, ``(..., n_control, 3)``; the control
            points are a fresh array.
        """
        p = entry.problem
        q = self.n_interior
        if self._moves_knots:
            ak = action[..., :q]
            gap = np.empty(knots.shape[:-1] + (q + 1,))  # np.diff(prepend, append): 5x slower
            gap[..., 0] = knots[..., 0]
            np.subtract(knots[..., 1:], knots[..., :-1], out=gap[..., 1:-1])
            gap[..., -1] = 1.0 - knots[..., -1]
            # Right gap for positive moves, left gap for negative ones: stays within neighbours.
            move = ak * self.knot_step_fraction * np.where(ak > 0.0, gap[..., 1:], gap[..., :-1])
            knots = p.repair(knots + move)
            full = p.full_knots(knots)
            c = p.fit(knots, full)
        else:
            c0 = entry.chord_control_points
            c = np.repeat(c0[None], len(offsets), axis=0) if offsets.ndim == 3 else c0.copy()
        if self._moves_points:
            step = action[..., q if self._moves_knots else 0 :].reshape(offsets.shape)
            offsets += step * self.max_offset_step_m
            np.clip(offsets, -self.max_offset_m, self.max_offset_m, out=offsets)
            c[..., 1:-1, :] += offsets
        return knots, full, c

    def observation_of(
        self,
        entry: PreparedScenario,
        knots: np.ndarray,
        spline_features: np.ndarray,
        j: float | np.ndarray,
        terms: dict,
        t: int,
        offsets: np.ndarray,
    ) -> np.ndarray:
        """The observation of one env or of a batch of ``N`` on one scenario.

        Parameters
        ----------
        entry : PreparedScenario
        knots : ndarray, shape (q,) or (N, q)
        spline_features : ndarray, shape (B, 3) or (N, B, 3)
            ``entry.featurizer`` of the current splines.
        j : float or ndarray, shape (N,)
        terms : dict of str to float or ndarray, shape (N,)
        t : int
            Steps taken in the episode.
        offsets : ndarray, shape (n_control - 2, 3) or (N, n_control - 2, 3)

        Returns
        -------
        ndarray, float32, shape (D,) or (N, D)
        """
        lead = knots.shape[:-1]
        lay = self.obs_layout
        obs = np.empty(lead + self.observation_space.shape, dtype=np.float32)
        obs[..., lay["knots"]] = 2.0 * knots - 1.0
        obs[..., lay["path"]] = entry.path_features.ravel()
        obs[..., lay["spline"]] = spline_features.reshape(lead + (-1,))
        obs[..., lay["global"]] = global_features(entry.j0, j, terms, (t / self.horizon,))
        if "offsets" in lay:
            obs[..., lay["offsets"]] = offsets.reshape(lead + (-1,)) / self.max_offset_m
        np.maximum(obs, -1.0, out=obs)  # np.clip costs twice as much at this size
        return np.minimum(obs, 1.0, out=obs)

    def current_spline(self) -> Spline:
        """The current spline (full knots, control points in m, degree 3)."""
        if self.entry is None:
            raise ResetNeeded("call reset() before current_spline()")
        return Spline(self._full, self._points, self.entry.problem.degree)

    @property
    def J(self) -> float:
        """Cost of the current spline."""
        return self._last_j

    def _render_title(self) -> str:
        return f"{self.entry.name}  step {self._t}/{self.horizon}  J={self._last_j:.4g}"

"""A native vector ``UavSpline-v0``: N episodes on one shared scenario, stepped in one batch.

Each env of a Gymnasium ``SyncVectorEnv`` has its own scenario and makes its own
``problem.fit`` / ``problem.cost`` calls. Here all ``num_envs`` episodes share one scenario (so
one :class:`~uav_spline_env.problem.Problem`) and every step is one batched ``repair`` /
``fit`` / ``cost`` call over all of them, which amortises the per-call overhead of the core.
Episodes never terminate and all truncate on the same step, so they stay in lockstep; at that
step a new scenario is drawn from the bank for all of them (``SAME_STEP`` autoreset: the
returned observation is the new episode's, the old one is in ``info["final_obs"]``).

:func:`to_sb3` adapts it to stable-baselines3's ``VecEnv`` interface.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from uav_spline_env.bspline import Spline
from uav_spline_env.config import CostConfig, check_integer
from uav_spline_env.cost import TERMS
from uav_spline_env.envs.scenario_source import N_BINS, PreparedScenario, ScenarioLike
from uav_spline_env.envs.uav_spline import (
    DEFAULT_HORIZON,
    INFO_METRICS,
    UavSplineEnv,
    check_action,
    render_frame,
    step_reward,
)

if TYPE_CHECKING:
    from stable_baselines3.common.vec_env import VecEnv

#: Most envs in one vector (each holds its episode's state).
MAX_ENVS = 100_000

__all__ = ["UavSplineVectorEnv", "to_sb3"]


class UavSplineVectorEnv(VectorEnv):
    """``num_envs`` ``UavSpline-v0`` episodes on one shared scenario, batched.

    Spaces, actions, observations and rewards are exactly those of
    :class:`~uav_spline_env.envs.uav_spline.UavSplineEnv` with the same arguments (each row
    of a batch is what that env would return), except that the scenario is shared: drawn from
    the bank on ``reset`` and at every (synchronised) episode end, or given by
    ``reset(options={"scenario": s})`` / ``{"problem": p}`` / ``{"index": i}`` for the next
    episode.

    Parameters
    ----------
    num_envs : int
    horizon : int, optional
        Episode length the observation's step fraction counts to, as the single env's
        (default ``max_episode_steps``, else 50).
    max_episode_steps : int, optional
        Time limit: episodes are truncated after ``min(horizon, max_episode_steps)`` steps, as
        ``gymnasium.make(id, horizon=..., max_episode_steps=...)`` truncates the single env
        (default: ``horizon``).
    info_metrics : {"never", "final", "always"}
        Default ``"never"``: the exact dense metrics cost ~2 ms per env.
    **kwargs
        As :class:`~uav_spline_env.envs.uav_spline.UavSplineEnv`.

    Notes
    -----
    ``infos`` holds ``J``, ``J0`` and ``terms`` (dict) as ``(num_envs,)`` arrays with the usual
    ``_key`` masks. Episodes end together and restart in the same step (``SAME_STEP``
    autoreset): that step returns the new episode's observation and info, and the ended
    episode's under ``final_obs`` (``(num_envs, D)``) and ``final_info`` (with the dense
    metrics when ``info_metrics="final"``).
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 4,
        "autoreset_mode": AutoresetMode.SAME_STEP,
    }

    def __init__(
        self,
        num_envs: int = 8,
        *,
        render_mode: str | None = None,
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
        horizon: int | None = None,
        max_episode_steps: int | None = None,
        info_metrics: str = "never",
    ) -> None:
        num_envs = check_integer("num_envs", num_envs, 1, MAX_ENVS)
        if max_episode_steps is not None:
            # Unbounded above, as TimeLimit's: only the horizon caps an episode.
            max_episode_steps = check_integer("max_episode_steps", max_episode_steps, 1,
                                              sys.maxsize)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if info_metrics not in INFO_METRICS:
            raise ValueError(f"info_metrics must be one of {INFO_METRICS}, got {info_metrics!r}")
        # The single env validates the arguments and defines spaces and layout.
        self.template = UavSplineEnv(
            action_mode=action_mode,
            reward_mode=reward_mode,
            split=split,
            bank_size=bank_size,
            scenarios=scenarios,
            n_control=n_control,
            cost=cost,
            n_bins=n_bins,
            knot_step_fraction=knot_step_fraction,
            max_offset_step_m=max_offset_step_m,
            max_offset_m=max_offset_m,
            horizon=next((h for h in (horizon, max_episode_steps) if h is not None),
                         DEFAULT_HORIZON),
            info_metrics="never",
        )
        tp = self.template
        self.num_envs = N = num_envs
        self.render_mode = render_mode
        self.info_metrics = info_metrics
        self.horizon = tp.horizon
        limit = self.horizon if max_episode_steps is None else max_episode_steps
        self.max_episode_steps = min(self.horizon, limit)
        self.single_observation_space = tp.observation_space
        self.single_action_space = tp.action_space
        self.observation_space = batch_space(tp.observation_space, N)
        self.action_space = batch_space(tp.action_space, N)
        self.obs_layout = tp.obs_layout
        self.source = tp.source
        self.entry: PreparedScenario | None = None
        q = tp.n_interior
        self._knots = np.zeros((N, q))
        self._full = np.zeros((N, q + 8))
        self._points = np.zeros((N, tp.n_control, 3))
        self._offsets = np.zeros((N, tp.n_control - 2, 3))
        self._last_c = np.zeros(N)
        self._last_j = np.zeros(N)
        self._t = 0
        self._masks = np.ones(N, dtype=bool)

    # --- episodes --------------------------------------------------------------------------

    def _start(self, entry: PreparedScenario) -> tuple[np.ndarray, dict[str, Any]]:
        """Every env at the chord fit of ``entry``: the first observation and info."""
        self.entry = entry
        N = self.num_envs
        self._knots[:] = entry.chord_knots
        self._full[:] = entry.chord_full_knots
        self._points[:] = entry.chord_control_points
        self._offsets[:] = 0.0
        self._last_c = np.zeros(N)  # fresh arrays: the last step's reward may alias them
        self._last_j = np.full(N, entry.j0)
        self._t = 0
        feats = np.broadcast_to(entry.chord_features, (N,) + entry.chord_features.shape)
        terms = {t: np.full(N, entry.terms0[t]) for t in TERMS}
        obs = self.template.observation_of(entry, self._knots, feats, self._last_j, terms, 0,
                                           self._offsets)
        return obs, self._infos(self._last_j, terms, False)

    def reset(
        self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None and not isinstance(seed, int | np.integer):
            seed = int(seed[0])  # one shared scenario: the first seed decides
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(int(seed))
        tp = self.template
        tp._np_random = self.np_random  # the template draws with the vector env's generator
        return self._start(tp._select(options))

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        e = self.entry
        if e is None:
            raise ResetNeeded("call reset() before step()")
        tp = self.template
        N = self.num_envs
        a = check_action(actions, (N,) + tp.action_space.shape, "actions")
        p = e.problem
        self._knots, self._full, self._points = tp.apply_action(
            e, self._knots, self._full, self._offsets, a
        )
        res = p.cost(self._full, self._points, samples=True)
        j = np.asarray(res.total, dtype=float)
        if not (np.isfinite(j).all() and (j > 0).all()):
            raise RuntimeError(f"{e.name}: invalid cost J={j!r} at step {self._t}")
        self._t += 1
        reward, self._last_c = step_reward(tp.reward_mode, j, e.j0, self._last_c)
        self._last_j = j
        obs = tp.observation_of(e, self._knots, e.featurizer(res), j, res.terms, self._t,
                                self._offsets)
        done = self._t >= self.max_episode_steps
        infos = self._infos(j, res.terms, done)
        terminated = np.zeros(N, dtype=bool)
        truncated = np.full(N, done)
        if done:
            # Same-step autoreset, as Gymnasium's: the new episode's obs and info, the ended
            # one's under final_obs / final_info.
            final_obs, final_info = obs, infos
            tp._np_random = self.np_random
            obs, infos = self._start(tp.source.sample(self.np_random))
            infos["final_obs"], infos["_final_obs"] = final_obs, self._masks.copy()
            infos["final_info"], infos["_final_info"] = final_info, self._masks.copy()
        return obs, np.asarray(reward, dtype=np.float64), terminated, truncated, infos

    # --- helpers ---------------------------------------------------------------------------

    def _infos(self, j: np.ndarray, terms: dict, final: bool) -> dict[str, Any]:
        m = self._masks
        infos: dict[str, Any] = {
            "J": np.array(j, dtype=float),
            "_J": m.copy(),
            "J0": np.full(self.num_envs, self.entry.j0),
            "_J0": m.copy(),
            "terms": {t: np.array(terms[t], dtype=float) for t in TERMS},
            "_terms": m.copy(),
        }
        if self.info_metrics == "always" or (final and self.info_metrics == "final"):
            from uav_spline_env.metrics import compute_metrics

            p = self.entry.problem
            mets = [compute_metrics(p.scenario, s, p.cost_config.limits)
                    for s in self.current_splines()]
            infos["collision_free"] = np.array([mt.collision_free for mt in mets])
            infos["_collision_free"] = m.copy()
            infos["metrics"] = np.array([mt.as_dict() for mt in mets], dtype=object)
            infos["_metrics"] = m.copy()
        return infos

    def current_splines(self) -> list[Spline]:
        """The current spline of every env."""
        if self.entry is None:
            raise ResetNeeded("call reset() first")
        d = self.entry.problem.degree
        return [Spline(k, c, d) for k, c in zip(self._full, self._points, strict=True)]

    def render(self) -> tuple[np.ndarray, ...] | None:
        """``"rgb_array"``: one uint8 (H, W, 3) frame per env."""
        if self.render_mode is None:
            return None
        p = self.entry.problem
        return tuple(render_frame(p, s, f"{self.entry.name} env {i} step {self._t}")
                     for i, s in enumerate(self.current_splines()))

    def close_extras(self, **kwargs: Any) -> None:
        self.template.close()


def to_sb3(venv: UavSplineVectorEnv) -> VecEnv:
    """A stable-baselines3 ``VecEnv`` over a :class:`UavSplineVectorEnv`.

    Dones are ``terminated | truncated``; ``infos[i]`` holds ``J``, ``J0``, ``terms`` and, on
    the final step, ``terminal_observation`` and ``TimeLimit.truncated`` (SB3's conventions).
    SB3 is imported only here.
    """
    return _sb3_adapter_class()(venv)


_ADAPTER: type | None = None


def _sb3_adapter_class() -> type:
    global _ADAPTER
    if _ADAPTER is not None:
        return _ADAPTER
    from stable_baselines3.common.vec_env import VecEnv

    def _row(infos: dict, i: int) -> dict:
        """Env ``i``'s info from the vector env's batched ``infos``, as SB3 lists them."""
        return {
            "J": float(infos["J"][i]),
            "J0": float(infos["J0"][i]),
            "terms": {t: float(v[i]) for t, v in infos["terms"].items()},
        }

    class _Adapter(VecEnv):
        def __init__(self, venv: UavSplineVectorEnv) -> None:
            self.venv = venv
            super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
            self._actions: np.ndarray | None = None

        def reset(self) -> np.ndarray:
            seed = self._seeds[0]
            # set_options gives each env its own dict; the native env takes one for all.
            options = self._options[0] or None
            if any((o or None) != options for o in self._options):
                self._reset_options()
                raise ValueError("the native vector env resets every env with the same "
                                 "options; set_options() gave different ones")
            obs, infos = self.venv.reset(seed=seed, options=options)
            self.reset_infos = [_row(infos, i) for i in range(self.num_envs)]
            self._reset_seeds()
            self._reset_options()
            return obs

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = actions

        def step_wait(self):
            obs, rew, term, trunc, infos = self.venv.step(self._actions)
            dones = term | trunc
            out = []
            for i in range(self.num_envs):
                # SB3 reports an ended episode's last step (DummyVecEnv's convention).
                d = _row(infos["final_info"] if dones[i] else infos, i)
                if dones[i]:
                    d["terminal_observation"] = infos["final_obs"][i]
                    d["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
                out.append(d)
            return obs, rew.astype(np.float32), dones, out

        def close(self) -> None:
            self.venv.close()

        def get_attr(self, attr_name: str, indices=None) -> list:
            return [getattr(self.venv, attr_name)] * len(self._get_indices(indices))

        def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
            setattr(self.venv, attr_name, value)

        def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list:
            result = getattr(self.venv, method_name)(*args, **kwargs)
            return [result] * len(self._get_indices(indices))

        def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
            return [False] * len(self._get_indices(indices))

    _ADAPTER = _Adapter
    return _ADAPTER

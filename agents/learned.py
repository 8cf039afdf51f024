"""Learned knot policies: a PPO policy trained on ``UavSplinePlace-v0`` as a solver.

* ``ppo`` — the policy places every interior knot from one inference (the env's observation
  of the problem, the saved ``VecNormalize`` statistics, the env's action map
  :func:`~uav_spline_env.envs.uav_spline_place.knots_from_action`); control points by the
  pinned least-squares fit. The policy is a Gaussian over placements: its mean, the
  chord-length knots (action 0) and 25 draws from it (at 2 and 3 times its standard
  deviation in turn) are scored in one batched fit-and-cost call, then 13 draws around the
  best of them (at its standard deviation) unless that is the chord-length knots, and the
  lowest J is kept (sampling decoding, as learned routing heuristics do). Where that spline
  still comes within an obstacle's clearance band (buffer + margin), up to two rounds of
  knot warping (:mod:`agents.warp`) gather its knots there. A chord-length fit within 1 %
  of J's lower bound (a straight track clear of obstacles) is kept without inference.
  ``ppo-greedy`` is the mean action alone.
* ``ppo+refine`` — ``ppo``'s knots, then the curvature-aware refinement
  (:func:`agents.refine.refine`). As in ``ga+refine``, the chord-length knots are refined
  too (when ``ppo`` did not keep them) and the better result kept (safe first), and if
  neither is safe the problem escalates to more control points with chord knots (the policy
  is trained for a fixed count), then falls back on the planner's track and on the track
  split into short pieces (as ``ga+refine``: :func:`agents.refine.escalate`).
* ``ppo+ga`` — "PPO-guided knot search": ``ppo``'s knots (its draws' best, not warped)
  seed a short GA (10 % of the default budget: population 64, 10 generations).
* ``ppo-refine-env`` — a closed-loop policy trained on ``UavSpline-v0``: from the chord-length
  knots it moves the knots for the env's episode (50 steps), seeing the current spline's
  curvature and clearance after every step; the lowest-J spline of the episode is kept.

Compute time counts building the observation, inference, fitting and any search; not loading
the model (done once, when the solver is built).

The shipped policies live in ``agents/policies/ppo_place/`` and
``agents/policies/ppo_refine_env/`` (``model.zip``, ``vecnormalize.pkl``, ``config.json``),
trained by ``uav-spline train`` (see the README).
"""

from __future__ import annotations

import functools
import hashlib
import json
import pickle
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.ga import GAConfig, initial_population, run_ga
from agents.refine import (
    ESCALATION_GROWTH,
    ESCALATION_STEPS,
    Attempt,
    RefineConfig,
    best_of,
    escalate,
    refine,
)
from agents.registry import SolverUnavailable
from agents.solver import make_solution, seeded_rng
from agents.warp import DEFAULT_WARP_ROUNDS, warp_search
from uav_spline_env.bspline import Spline
from uav_spline_env.config import SplineConfig
from uav_spline_env.cost import lower_bound
from uav_spline_env.envs.scenario_source import (
    N_BINS,
    ChordFit,
    PreparedScenario,
    fit_chord,
    prepare_problem,
)
from uav_spline_env.envs.uav_spline import UavSplineEnv
from uav_spline_env.envs.uav_spline_place import (
    DEFAULT_ALPHA,
    knots_from_action,
    observation,
    observation_layout,
    warm_up,
)
from uav_spline_env.problem import Problem
from uav_spline_env.solution import Solution

__all__ = [
    "CERTIFY_MIN_SAMPLES",
    "CHECKPOINT_NAME",
    "DEFAULT_CERTIFY",
    "DEFAULT_POLICY_DIR",
    "DEFAULT_REFINE_POLICY_DIR",
    "DEFAULT_SAMPLES",
    "DEFAULT_TEMPERATURES",
    "MAX_SAMPLES",
    "KnotPolicy",
    "PPOGASolver",
    "PPORefineEnvSolver",
    "PPORefineSolver",
    "PPOSolver",
    "greedy_solver",
    "load_policy",
    "numpy_actor",
    "read_run_config",
]

#: The policies shipped with the project: knot placement, and closed-loop knot refinement.
DEFAULT_POLICY_DIR = Path(__file__).resolve().parent / "policies" / "ppo_place"
DEFAULT_REFINE_POLICY_DIR = Path(__file__).resolve().parent / "policies" / "ppo_refine_env"

#: File name of a training run's checkpoint, ``DIR/checkpoints/model_<steps>_steps.zip``.
CHECKPOINT_NAME = re.compile(r"model_(\d+)_steps\.zip")

#: Knot vectors ``ppo`` scores: the mean action, the chord-length knots and 25 draws, then
#: 13 draws around the best of those (40: as many as keep it at 1/50 of the GA's time with a
#: margin, on 2 busy cores; 48 were 1-2 % better in J, see the README).
DEFAULT_SAMPLES = 40
#: Scales of the policy's standard deviation for those draws, taken in turn (half of them
#: wider: chosen on the validation scenarios, see the README).
DEFAULT_TEMPERATURES = (2.0, 3.0)
#: ``ppo`` keeps the chord-length knots, without inference, when their J is within this share
#: of J's lower bound (:func:`uav_spline_env.cost.lower_bound`): no placement can gain more.
DEFAULT_CERTIFY = 0.01
#: Fewest cost samples for that shortcut: with fewer, J's trapezoidal length can fall short
#: of the start-goal distance by more than ``DEFAULT_CERTIFY`` (the default is 256).
CERTIFY_MIN_SAMPLES = 64
#: Most draws in one solve: all are fitted and scored in one batch (~45 kB each).
MAX_SAMPLES = 4096

#: The short GA of ``ppo+ga``: 10 % of the default 64 x 100 budget.
GUIDED_GA = GAConfig(population=64, generations=10, stall_generations=10)


@dataclass(frozen=True, eq=False)
class KnotPolicy:
    """A trained ``UavSplinePlace-v0`` policy with its observation normalisation.

    Attributes
    ----------
    model : stable_baselines3.PPO
    obs_mean, obs_var : ndarray, shape (D,)
        ``VecNormalize`` running statistics (mean 0, variance 1 when not normalised).
    clip_obs, epsilon : float
    n_control, n_bins : int
        Env settings the policy was trained with.
    alpha : float
        Residual log-scale of the action map (``UavSplinePlace-v0``).
    path : Path
    env_id : str
        The env it was trained on.
    env_kwargs : dict
        Its ``env_kwargs`` (from ``config.json``).
    actor : tuple, optional
        The actor as numpy layers (:func:`numpy_actor`); None infers with torch.
    algo : str
        ``"ppo"`` (a Gaussian over actions) or ``"sac"`` (a tanh-squashed Gaussian).
    fingerprint : str
        Digest of the files loaded (model, statistics, config).
    """

    model: Any
    obs_mean: np.ndarray
    obs_var: np.ndarray
    clip_obs: float
    epsilon: float
    n_control: int
    n_bins: int
    alpha: float
    path: Path
    env_id: str = "UavSplinePlace-v0"
    env_kwargs: dict = field(default_factory=dict)
    actor: tuple | None = None
    algo: str = "ppo"
    fingerprint: str = ""

    def action_distribution(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and standard deviation of the policy's Gaussian at one raw observation.

        Parameters
        ----------
        obs : ndarray, shape (D,)
            The env's observation (normalised here with the saved statistics).

        Returns
        -------
        mean, std : ndarray, shape (A,)
            Before the env's clipping to [-1, 1] (for SAC, before its tanh squashing:
            :meth:`deterministic_action` applies it).
        """
        obs = np.clip((obs - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon),
                      -self.clip_obs, self.clip_obs)
        if self.actor is not None:
            # The MLP in numpy: a few small matmuls, free of torch's per-call and threading
            # overhead (which dominate at batch size 1).
            layers, log_std = self.actor
            x = obs
            for weight, bias, act in layers:
                x = weight @ x + bias
                if act is not None:
                    x = act(x)
            return x, np.exp(log_std)
        import torch

        x = torch.as_tensor(obs[None], dtype=torch.float32)
        with torch.no_grad():
            if self.algo == "sac":
                mean_t, log_std_t, _ = self.model.actor.get_action_dist_params(x)
                mean, std = mean_t.numpy()[0], np.exp(log_std_t.numpy()[0])
            else:
                dist = self.model.policy.get_distribution(x).distribution
                mean, std = dist.mean.numpy()[0], dist.stddev.numpy()[0]
        return mean.astype(float), std.astype(float)

    def deterministic_action(self, obs: np.ndarray) -> np.ndarray:
        """The policy's deterministic action at one raw observation, shape (A,)."""
        mean, _ = self.action_distribution(obs)
        return np.tanh(mean) if self.algo == "sac" else mean

    def distribution(
        self,
        problem: Problem,
        chord_fit: ChordFit | None = None,
    ) -> tuple[PreparedScenario, np.ndarray, np.ndarray]:
        """The env's observation of ``problem`` and the policy's Gaussian there.

        ``chord_fit`` is the problem's chord-length fit when already at hand
        (:func:`~uav_spline_env.envs.scenario_source.fit_chord`).

        Returns
        -------
        entry : PreparedScenario
            What the observation was built from (its ``chord_knots`` are the action map's
            base knots).
        mean, std : ndarray, shape (A,)
            As :meth:`action_distribution`.
        """
        self.check_problem(problem)
        entry = prepare_problem(problem, self.n_bins, chord_fit)
        obs = observation(entry, observation_layout(problem.n_interior, self.n_bins))
        return (entry, *self.action_distribution(obs))

    def check_problem(self, problem: Problem) -> None:
        """Raise ValueError unless ``problem`` has the policy's control-point count."""
        if problem.n_control != self.n_control:
            raise ValueError(
                f"policy {self.path} places knots for {self.n_control} control points, "
                f"the problem has {problem.n_control}"
            )

    def squash(self, raw: np.ndarray) -> np.ndarray:
        """Actions in [-1, 1] from Gaussian draws: clipped, as the env clips them (SAC's
        tanh first). Shape unchanged."""
        return np.clip(np.tanh(raw) if self.algo == "sac" else raw, -1.0, 1.0)


def numpy_actor(policy: Any) -> tuple | None:
    """The actor of an SB3 ``MlpPolicy`` as float64 numpy layers, or None for other policies.

    Returns
    -------
    (layers, log_std) or None
        ``layers`` is a tuple of ``(weight (out, in), bias (out,), activation or None)``;
        ``log_std`` the Gaussian's state-independent log standard deviation, shape (A,).
    """
    import torch
    from stable_baselines3.common.distributions import DiagGaussianDistribution
    from stable_baselines3.common.torch_layers import FlattenExtractor

    activations = {torch.nn.Tanh: np.tanh, torch.nn.ReLU: lambda x: np.maximum(x, 0.0)}
    if not (isinstance(policy.action_dist, DiagGaussianDistribution)
            and isinstance(policy.pi_features_extractor, FlattenExtractor)):
        return None
    modules = [*policy.mlp_extractor.policy_net, policy.action_net]
    layers: list = []
    for m in modules:
        if isinstance(m, torch.nn.Linear):
            w = m.weight.detach().cpu().numpy().astype(float)
            layers.append([w, m.bias.detach().cpu().numpy().astype(float), None])
        elif type(m) in activations and layers and layers[-1][2] is None:
            layers[-1][2] = activations[type(m)]
        else:
            return None
    log_std = policy.log_std.detach().cpu().numpy().astype(float)
    return tuple(tuple(layer) for layer in layers), log_std


def _normalises_observations(normalize: Any) -> bool:
    """Whether an rl-zoo3 ``normalize`` entry (bool or VecNormalize kwargs) scales observations."""
    return bool(normalize.get("norm_obs", True)) if isinstance(normalize, dict) else bool(normalize)


def read_run_config(path: Path) -> dict[str, Any]:
    """A training run's ``config.json`` (written by ``uav-spline train``) as a dict.

    Raises
    ------
    SolverUnavailable
        When it is unreadable or not a JSON object (the message names the file).
    """
    try:
        cfg = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise SolverUnavailable(f"{path}: cannot read the run's configuration ({exc})") from None
    if not isinstance(cfg, dict):
        raise SolverUnavailable(f"{path}: expected a JSON object (the run's configuration)")
    return cfg


def load_policy(model_dir: str | Path | None = None) -> KnotPolicy:
    """Load a policy folder written by ``uav-spline train`` (cached per resolved path).

    The folder holds ``model.zip``, ``config.json`` (the env id and env kwargs it was trained
    with) and, when it was trained with observation normalisation, ``vecnormalize.pkl``.
    ``model_dir`` may also name a model file: one beside those two, or a run's checkpoint
    ``DIR/checkpoints/model_<N>_steps.zip`` (with ``DIR/config.json`` and the statistics
    saved with it, ``model_vecnormalize_<N>_steps.pkl``).

    Raises
    ------
    SolverUnavailable
        When a file is missing or unreadable (the message names it), or the policy observes
        another observation size than its env has now (trained before the observation
        changed).
    """
    path = Path(model_dir) if model_dir is not None else DEFAULT_POLICY_DIR
    return _load_policy(path.expanduser().resolve())


@functools.lru_cache(maxsize=8)
def _load_policy(path: Path) -> KnotPolicy:
    import gymnasium
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import VecNormalize

    import uav_spline_env  # noqa: F401 - registers the ids

    zip_path = path / "model.zip" if path.is_dir() else path
    folder = zip_path.parent
    if not zip_path.exists():
        raise SolverUnavailable(f"no trained policy at {zip_path}")
    cfg_path, stats = folder / "config.json", folder / "vecnormalize.pkl"
    checkpoint = CHECKPOINT_NAME.fullmatch(zip_path.name)
    if checkpoint and folder.name == "checkpoints":
        # A run's checkpoint: the run's config, the statistics saved with that checkpoint.
        cfg_path = folder.parent / "config.json"
        stats = folder / f"model_vecnormalize_{checkpoint.group(1)}_steps.pkl"
    if not cfg_path.exists():
        raise SolverUnavailable(
            f"{cfg_path}: missing (uav-spline train writes it: the policy's env and settings)"
        )
    cfg = read_run_config(cfg_path)
    algo = str(cfg.get("algo", "ppo"))
    algo_cls = {"ppo": PPO, "sac": SAC}.get(algo)
    if algo_cls is None:
        raise SolverUnavailable(f"{cfg_path}: algo: unsupported {algo!r} (ppo or sac)")
    hyperparams = cfg.get("hyperparams", {}) or {}
    if not isinstance(hyperparams, dict):
        raise SolverUnavailable(f"{cfg_path}: hyperparams: expected an object")
    env_kwargs = hyperparams.get("env_kwargs", {}) or {}
    if not isinstance(env_kwargs, dict):
        raise SolverUnavailable(f"{cfg_path}: hyperparams.env_kwargs: expected an object")
    env_kwargs = dict(env_kwargs)
    env_id = str(cfg.get("env_id", "UavSplinePlace-v0"))
    if env_id not in gymnasium.registry:
        raise SolverUnavailable(f"{cfg_path}: env_id: {env_id!r} is not a registered environment")
    try:
        # The envs' defaults where the training kwargs left them out.
        n_control = int(env_kwargs.get("n_control", SplineConfig().n_control))
        n_bins = int(env_kwargs.get("n_bins", N_BINS))
        alpha = float(env_kwargs.get("alpha", DEFAULT_ALPHA))
        # Just the spaces: without its scenario source (a relative path, or a large bank).
        spaces_kwargs = {k: v for k, v in env_kwargs.items()
                         if k not in ("scenarios", "bank_size")}
        env = gymnasium.spec(env_id).make(**spaces_kwargs)
    except (TypeError, ValueError) as exc:
        raise SolverUnavailable(f"{cfg_path}: hyperparams.env_kwargs: {exc}") from None
    expected = int(np.prod(env.observation_space.shape))
    env.close()
    try:
        model = algo_cls.load(str(zip_path), device="cpu")
    except Exception as exc:  # noqa: BLE001 - SB3 raises anything from zip, torch or pickle
        raise SolverUnavailable(f"{zip_path}: cannot load ({type(exc).__name__}: {exc})") from None
    dim = int(np.prod(model.observation_space.shape))
    mean, var, clip_obs, eps = np.zeros(dim), np.ones(dim), np.inf, 0.0
    if stats.exists():
        try:
            with open(stats, "rb") as fh:
                norm = pickle.load(fh)
        except Exception as exc:  # noqa: BLE001 - a damaged pickle raises anything
            raise SolverUnavailable(f"{stats}: cannot read ({type(exc).__name__})") from None
        if not isinstance(norm, VecNormalize):
            raise SolverUnavailable(f"{stats}: not VecNormalize statistics "
                                    f"({type(norm).__name__})")
        if norm.norm_obs:
            mean, var = norm.obs_rms.mean, norm.obs_rms.var
            clip_obs, eps = float(norm.clip_obs), float(norm.epsilon)
    elif _normalises_observations(hyperparams.get("normalize", False)):
        raise SolverUnavailable(
            f"{stats}: missing (the policy was trained on normalised observations)"
        )
    if dim != expected:
        raise SolverUnavailable(
            f"policy {zip_path} observes {dim} entries, {env_id} here has {expected} "
            "(the observation changed since it was trained): retrain it"
        )
    actor = numpy_actor(model.policy) if algo == "ppo" else None
    digest = hashlib.sha256()
    for f in (zip_path, cfg_path, stats):
        if f.exists():
            digest.update(f.read_bytes())
    # With the model: a solver's first solve must not time compiling the observation's kernels.
    warm_up()
    return KnotPolicy(model, np.asarray(mean, float), np.asarray(var, float), clip_obs, eps,
                      n_control, n_bins, alpha, folder, env_id, env_kwargs, actor, algo,
                      digest.hexdigest()[:16])


@dataclass(frozen=True)
class PPOSolver:
    """The policy's knots, control points by the pinned least-squares fit.

    One inference gives the policy's action distribution. The first round takes the mean
    action, the chord-length knots when ``chord``, and draws at ``temperatures`` times its
    standard deviation in turn (seeded by ``seed``); the last ``local_fraction`` of the
    ``samples`` (rounded down) are drawn in a second round around the first round's best
    action, at ``local_temperature`` times the standard deviation — unless that is the
    chord-length knots: then none of the policy's placements improved on them, and the solve
    ends there (a little J traded for time). Each round is fitted and
    scored in one batched call, and the knots with the lowest J are kept. Then, where that
    spline breaks the clearance band (or leaves the airspace), up to ``warp_rounds`` rounds
    of knot warping (:func:`agents.warp.warp_search`, while the obstacle term is at least
    half of J): its knots gathered where it does so, in several ways scored in one batch,
    the best kept while it lowers J. More knots where the fit cuts a corner of the
    collision-free track let it follow the track there; the policy's placement says where
    the knots should be elsewhere. ``samples=1`` is the
    deterministic policy alone (``ppo-greedy``), without warping.

    First of all (with ``samples > 1``), the chord-length fit is scored: when its J is within
    ``certify`` of J's lower bound (:func:`uav_spline_env.cost.lower_bound`, reached only by
    a straight track clear of obstacles), no knot placement can improve it by more (up to
    the quadrature of the length; at least :data:`CERTIFY_MIN_SAMPLES` cost samples are
    needed), and it is returned as it is, without inference (a GA on such a problem
    converges within its first generations).

    Parameters
    ----------
    name : str
    model_dir : str, optional
        Policy folder (default :data:`DEFAULT_POLICY_DIR`).
    samples : int
        Knot vectors scored, in [1, :data:`MAX_SAMPLES`] (default :data:`DEFAULT_SAMPLES`).
    temperatures : tuple of float
        Scales of the policy's standard deviation, >= 0 (default
        :data:`DEFAULT_TEMPERATURES`).
    chord : bool
        Score the chord-length knots as one of the samples when round one has room for them
        beside the mean action (default True): on easy layouts
        the chord fit is often within a few per cent of the GA, where the policy's draws
        scatter around it.
    local_fraction : float
        Share of ``samples`` in the second round, in [0, 1) (default 1/3: 27 + 13 of 40).
    local_temperature : float
        Scale of the standard deviation in the second round, >= 0 (default 1).
    certify : float
        Relative distance to J's lower bound within which the chord-length fit is kept
        without inference, >= 0; 0 never, nor with ``samples=1`` (the policy alone; default
        :data:`DEFAULT_CERTIFY`, 1 %).
    warp_rounds : int
        Rounds of knot warping after the draws, >= 0 (default
        :data:`agents.warp.DEFAULT_WARP_ROUNDS`, 2; 0 none).
    """

    name: str = "ppo"
    model_dir: str | None = None
    samples: int = DEFAULT_SAMPLES
    temperatures: tuple[float, ...] = DEFAULT_TEMPERATURES
    chord: bool = True
    local_fraction: float = 1 / 3
    local_temperature: float = 1.0
    certify: float = DEFAULT_CERTIFY
    warp_rounds: int = DEFAULT_WARP_ROUNDS
    policy: KnotPolicy = field(init=False, repr=False, compare=False)
    _scales: np.ndarray = field(init=False, repr=False, compare=False)
    _n_local: int = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        temps = tuple(float(t) for t in np.atleast_1d(self.temperatures))
        if int(self.samples) != self.samples:
            raise ValueError(f"samples must be an integer, got {self.samples!r}")
        object.__setattr__(self, "samples", int(self.samples))
        if not 1 <= self.samples <= MAX_SAMPLES or not temps or not all(
                t >= 0 for t in temps):
            raise ValueError(f"samples must be in [1, {MAX_SAMPLES}] and temperatures a "
                             f"non-empty tuple of values >= 0, got {self.samples!r} and "
                             f"{self.temperatures!r}")
        if not (0 <= self.local_fraction < 1 and self.local_temperature >= 0
                and self.certify >= 0):
            raise ValueError(f"local_fraction must be in [0, 1), local_temperature and certify "
                             f">= 0, got {self.local_fraction!r}, {self.local_temperature!r} "
                             f"and {self.certify!r}")
        if int(self.warp_rounds) != self.warp_rounds or self.warp_rounds < 0:
            raise ValueError(f"warp_rounds must be an integer >= 0, got {self.warp_rounds!r}")
        object.__setattr__(self, "warp_rounds", int(self.warp_rounds))
        object.__setattr__(self, "temperatures", temps)
        n_local = int(self.samples * self.local_fraction)
        n_first = self.samples - n_local
        draws = n_first - 1 - (self.chord and n_first >= 2)
        # Per row of round one: 0 for the mean action, then the temperatures in turn.
        object.__setattr__(self, "_scales", np.r_[0.0, np.resize(temps, draws)][:, None])
        object.__setattr__(self, "_n_local", n_local)
        policy = load_policy(self.model_dir)
        if policy.env_id != "UavSplinePlace-v0":
            raise SolverUnavailable(
                f"policy {policy.path} was trained on {policy.env_id}, not UavSplinePlace-v0"
            )
        object.__setattr__(self, "policy", policy)

    @property
    def n_control(self) -> int:
        """Control points the policy places knots for (problems must have as many)."""
        return self.policy.n_control

    @property
    def fingerprint(self) -> str:
        """Digest of the policy's files (see :class:`agents.solver.Solver`)."""
        return self.policy.fingerprint

    def best_spline(self, problem: Problem, rng: np.random.Generator) -> tuple[Spline, int]:
        """The lowest-J of the policy's ``samples`` placements (its pinned least-squares
        spline), and how many were scored; or the chord-length fit and 1, when it is within
        ``certify`` of J's lower bound."""
        policy = self.policy
        policy.check_problem(problem)
        chord = fit_chord(problem)
        # The bound holds up to the quadrature of the curve's length: only with enough samples.
        if (self.certify and self.samples > 1
                and len(problem.sample_params) >= CERTIFY_MIN_SAMPLES
                and float(chord.cost.total[0]) <= (1 + self.certify) * lower_bound(problem)):
            return Spline(chord.full_knots, chord.control_points, problem.degree), 1
        entry, mean, std = policy.distribution(problem, chord)

        def score(
            draws: np.ndarray,
        ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
            """The lowest J of a batch of draws (NaN never), with its draw, knots, control
            points and per-sample shares of the obstacle term."""
            actions = policy.squash(draws)
            cand = knots_from_action(problem, actions, policy.alpha, base_knots=entry.chord_knots)
            res, c = problem.cost_of_knots(cand, samples=True)
            i = int(np.argmin(res.ranked_total))
            # Searched around next: PPO's action as the env clips it, SAC's draw before tanh.
            centre = draws[i] if policy.algo == "sac" else actions[i]
            return float(res.total[i]), centre, cand[i], c[i], res.samples["obstacle"][i]

        n_local = self._n_local
        # Round one: the mean action (scale 0), then draws at the temperatures in turn.
        draws = mean + (self._scales * std) * rng.standard_normal((len(self._scales), mean.size))
        if self.samples == 1:
            knots = knots_from_action(problem, policy.squash(draws[0]), policy.alpha,
                                      base_knots=entry.chord_knots)
            return problem.spline_from_knots(knots), 1
        best = score(draws)
        with_chord = self.chord and self.samples - n_local >= 2
        scored = len(draws) + with_chord
        if with_chord and entry.j0 < best[0]:
            # Action 0, the chord-length knots: scored already, for the observation (J0). None
            # of the policy's placements beat them, so there is none to search round: the
            # second round is skipped, trading a little J for time (the README's figures).
            best = (entry.j0, np.zeros_like(mean), entry.chord_knots,
                    entry.chord_control_points.copy(),  # not the observation's frozen array
                    chord.cost.samples["obstacle"][0])
            n_local = 0
        if n_local:
            # Round two, around the best placement: the policy's draws land near a good
            # basin more often than in it (the README's decoding table).
            local = best[1] + (self.local_temperature * std) * rng.standard_normal(
                (n_local, mean.size))
            best = min(best, score(local), key=lambda r: r[0])
            scored += n_local
        warped = warp_search(problem, best[2], best[3], best[0], best[4], self.warp_rounds)
        # The batch's own fit: refitting the winner would give the same control points.
        spline = Spline(problem.full_knots(warped.knots), warped.control_points, problem.degree)
        return spline, scored + warped.evaluations

    def best_knots(self, problem: Problem, rng: np.random.Generator) -> tuple[np.ndarray, int]:
        """The interior knots of :meth:`best_spline`, and how many placements were scored."""
        spline, scored = self.best_spline(problem, rng)
        return spline.interior_knots, scored

    def solve(self, problem: Problem, *, seed: int = 0) -> Solution:
        t0 = time.perf_counter()
        spline, scored = self.best_spline(problem, seeded_rng(seed))
        elapsed = time.perf_counter() - t0
        return make_solution(problem, self.name, spline, elapsed, scored, seed)


def greedy_solver(**options: Any) -> PPOSolver:
    """``ppo-greedy``: the deterministic policy alone (one knot vector, no sampling, and no
    shortcut to the chord-length knots)."""
    return PPOSolver(name="ppo-greedy", samples=1, **options)


@dataclass(frozen=True)
class _PolicyGuided:
    """What the solvers that start from ``ppo``'s knots share: that placer, and its policy's
    control-point count and fingerprint.

    Parameters
    ----------
    name : str
    model_dir : str, optional
        Policy folder (default :data:`DEFAULT_POLICY_DIR`).
    samples : int
        ``ppo``'s knot vectors (default :data:`DEFAULT_SAMPLES`; its other settings are
        :class:`PPOSolver`'s defaults).
    warp_rounds : int
        ``ppo``'s rounds of knot warping (default :data:`agents.warp.DEFAULT_WARP_ROUNDS`;
        ``ppo+ga``: 0, the GA being the search).
    """

    name: str = ""
    model_dir: str | None = None
    samples: int = DEFAULT_SAMPLES
    warp_rounds: int = DEFAULT_WARP_ROUNDS
    placer: PPOSolver = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        placer = PPOSolver(model_dir=self.model_dir, samples=self.samples,
                           warp_rounds=self.warp_rounds)
        object.__setattr__(self, "placer", placer)

    @property
    def n_control(self) -> int:
        """Control points the policy places knots for (problems must have as many)."""
        return self.placer.n_control

    @property
    def fingerprint(self) -> str:
        """Digest of the policy's files (see :class:`agents.solver.Solver`)."""
        return self.placer.fingerprint


@dataclass(frozen=True)
class PPORefineSolver(_PolicyGuided):
    """The policy's knots, then curvature-aware refinement (safe first, then lowest J)."""

    name: str = "ppo+refine"
    config: RefineConfig = field(default_factory=RefineConfig)
    include_chord: bool = True
    growth: float = ESCALATION_GROWTH
    max_growth: int = ESCALATION_STEPS

    def solve(self, problem: Problem, *, seed: int = 0) -> Solution:
        t0 = time.perf_counter()

        def attempt(level: Problem) -> Attempt:
            if level is not problem:
                # More control points than the policy knows: chord knots, as chord+refine.
                r = refine(level, level.spline_from_knots(level.chord_knots()), self.config)
                return r, r.history, r.evaluations + 1
            spline, scored = self.placer.best_spline(problem, seeded_rng(seed))
            starts = [spline]
            if self.include_chord:
                chord = problem.chord_knots()
                # Unless ppo kept the chord knots themselves: refining them twice gains nothing.
                if not np.array_equal(spline.interior_knots, chord):
                    starts.append(problem.spline_from_knots(chord))
            results = [refine(problem, start, self.config) for start in starts]
            best = best_of(results)
            return best, best.history, scored + len(starts) - 1 + sum(r.evaluations
                                                                      for r in results)

        best, history, evaluations = escalate(problem, attempt, self.growth, self.max_growth,
                                              self.name, fallback=self.config)
        elapsed = time.perf_counter() - t0
        return make_solution(problem, self.name, best.spline, elapsed, evaluations, seed,
                             history)


@dataclass(frozen=True)
class PPOGASolver(_PolicyGuided):
    """PPO-guided knot search: the policy's knots (its draws, not warped) seed a short GA."""

    name: str = "ppo+ga"
    warp_rounds: int = 0
    ga: GAConfig = GUIDED_GA

    def solve(self, problem: Problem, *, seed: int = 0) -> Solution:
        t0 = time.perf_counter()
        rng = seeded_rng(seed)
        base, scored = self.placer.best_knots(problem, rng)
        init = initial_population(problem, self.ga.population, self.ga.init_scale, rng, base=base)
        res = run_ga(problem, self.ga, rng, initial=init)
        spline = problem.spline_from_knots(res.best)
        elapsed = time.perf_counter() - t0
        return make_solution(problem, self.name, spline, elapsed, res.evaluations + scored,
                             seed, res.history)


@dataclass(frozen=True)
class PPORefineEnvSolver:
    """A closed-loop ``UavSpline-v0`` policy rolled out for its episode from the chord knots.

    The deterministic policy (its mean action) acts on the env for the env's horizon; the
    env's J after every step decides, and the lowest-J spline of the episode (the chord fit
    included) is the solution. One J evaluation per step.
    """

    name: str = "ppo-refine-env"
    model_dir: str | None = None
    policy: KnotPolicy = field(init=False, repr=False, compare=False)
    env: UavSplineEnv = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        policy = load_policy(self.model_dir or DEFAULT_REFINE_POLICY_DIR)
        if policy.env_id != "UavSpline-v0":
            raise SolverUnavailable(
                f"policy {policy.path} was trained on {policy.env_id}, not UavSpline-v0"
            )
        # The training kwargs minus its scenarios; no dense metrics (the solver scores itself).
        env_kwargs = {k: v for k, v in policy.env_kwargs.items()
                      if k not in ("split", "bank_size", "scenarios")}
        object.__setattr__(self, "policy", policy)
        object.__setattr__(self, "env", UavSplineEnv(**{**env_kwargs, "info_metrics": "never"}))

    @property
    def n_control(self) -> int:
        """Control points the policy moves (problems must have as many)."""
        return self.policy.n_control

    @property
    def fingerprint(self) -> str:
        """Digest of the policy's files (see :class:`agents.solver.Solver`)."""
        return self.policy.fingerprint

    def solve(self, problem: Problem, *, seed: int = 0) -> Solution:
        t0 = time.perf_counter()
        env = self.env
        obs, info = env.reset(seed=seed, options={"problem": problem})
        best, best_j, history = env.current_spline(), info["J"], [info["J"]]
        for _ in range(env.horizon):
            obs, _, terminated, truncated, info = env.step(self.policy.deterministic_action(obs))
            if info["J"] < best_j:
                best, best_j = env.current_spline(), info["J"]
            history.append(best_j)
            if terminated or truncated:
                break
        elapsed = time.perf_counter() - t0
        return make_solution(problem, self.name, best, elapsed, len(history), seed,
                             tuple(history))


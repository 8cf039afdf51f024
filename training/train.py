"""Train a stable-baselines3 policy on a uav-spline environment (resumable).

Layout of ``--out DIR``::

    DIR/config.json              full configuration (CLI arguments, hyperparameters, versions)
    DIR/model.zip                final model          DIR/vecnormalize.pkl   its statistics
    DIR/checkpoints/model_<N>_steps.zip  + model_vecnormalize_<N>_steps.pkl
    DIR/eval/evaluations.npz     EvalCallback on the test split   DIR/best/best_model.zip
    DIR/tb/                      TensorBoard logs

Hyperparameters come from ``hyperparams/<algo>.yml`` (the rl-zoo3 file, keyed by env id), so
``uav-spline train`` and ``python -m rl_zoo3.train`` read the same numbers.
"""

from __future__ import annotations

import argparse
import ast
import functools
import json
import logging
import math
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from training.arguments import positive_int, seed_int
from training.errors import InputError, check_output
from training.interrupts import ignore_stop_signals, sigterm_as_interrupt, stop_workers

__all__ = ["TrainConfig", "add_arguments", "latest_checkpoint", "load_hyperparams", "run", "train"]

logger = logging.getLogger(__name__)

#: Folder of the rl-zoo3 hyperparameter files (repository root).
HYPERPARAMS_DIR = Path(__file__).resolve().parents[1] / "hyperparams"

#: Keys of an rl-zoo3 entry that are not algorithm constructor arguments.
_ZOO_KEYS = {
    "n_envs",
    "n_timesteps",
    "policy",
    "normalize",
    "env_wrapper",
    "frame_stack",
    "callback",
    "env_kwargs",
    "eval_freq",
    "checkpoint_freq",
}

#: rl-zoo3 keys this trainer does not implement (refused rather than silently ignored).
_UNSUPPORTED_KEYS = ("env_wrapper", "frame_stack", "callback", "vec_env_wrapper")

#: Values rl-zoo3 writes as Python source, and the keys that take ``lin_<value>`` schedules.
_SOURCE_KEYS = ("policy_kwargs", "replay_buffer_kwargs", "normalize")
_SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")

#: Ranges of numeric hyperparameters SB3 takes unchecked and fails on inside ``learn``
#: (no epoch, a discount or mixing factor outside [0, 1], a negative weight or count):
#: ``(low, high)``, both included.
_RANGES = {
    "gamma": (0.0, 1.0),
    "gae_lambda": (0.0, 1.0),
    "tau": (0.0, 1.0),
    "n_epochs": (1, math.inf),
    "n_steps": (1, math.inf),
    "batch_size": (1, math.inf),
    "ent_coef": (0.0, math.inf),
    "vf_coef": (0.0, math.inf),
    "max_grad_norm": (0.0, math.inf),
    "buffer_size": (1, math.inf),
    "learning_starts": (0, math.inf),
}


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Parameters
    ----------
    algo : str
        ``"ppo"`` or ``"sac"``.
    env_id : str
        A registered id, e.g. ``"UavSplinePlace-v0"``.
    timesteps : int
        Total environment steps to reach (a resumed run continues up to this number;
        default 2048).
    seed : int
        Default 0.
    n_envs : int
        Parallel environments (default 2).
    out : Path
        Run folder (default ``runs/train``).
    eval_freq : int
        Environment steps between evaluations on the test split (default 10,000).
    checkpoint_freq : int
        Environment steps between checkpoints (default 10,000).
    eval_episodes : int
        Test-split scenarios per evaluation (default 32).
    hyperparams : Path or None
        rl-zoo3 YAML file; default ``hyperparams/<algo>.yml``.
    progress_bar : bool
        SB3's progress bar (default True).
    vec_env : str
        ``"subproc"`` (default: one process per environment) or ``"dummy"`` (all in this
        process; faster on two cores, where the per-step policy call dominates).
    """

    algo: str
    env_id: str
    timesteps: int = 2048
    seed: int = 0
    n_envs: int = 2
    out: Path = Path("runs/train")
    eval_freq: int = 10_000
    checkpoint_freq: int = 10_000
    eval_episodes: int = 32
    hyperparams: Path | None = None
    progress_bar: bool = True
    vec_env: str = "subproc"


def _algo_class(name: str):
    from stable_baselines3 import PPO, SAC

    classes = {"ppo": PPO, "sac": SAC}
    if name not in classes:
        raise InputError(f"--algo: unknown algorithm {name!r}; choose from {', '.join(classes)}")
    return classes[name]


def _python_value(text: Any) -> Any:
    """A value rl-zoo3 writes as Python source, e.g. ``"dict(net_arch=[64, 64],
    activation_fn=nn.ReLU)"``: literals, ``dict(...)`` and torch names (``nn.*``, ``th.*``,
    ``torch.*``) only. Anything else raises ``ValueError``; non-strings pass through."""
    if not isinstance(text, str):
        return text
    import torch

    roots = {"nn": torch.nn, "th": torch, "torch": torch}

    def value(node: ast.AST) -> Any:
        if isinstance(node, ast.Call):
            if not (isinstance(node.func, ast.Name) and node.func.id == "dict") or node.args:
                raise ValueError(f"only dict(key=value, ...) calls, got {ast.unparse(node)}")
            if any(kw.arg is None for kw in node.keywords):
                raise ValueError("dict(**...) is not supported")
            return {kw.arg: value(kw.value) for kw in node.keywords}
        if isinstance(node, ast.Attribute):
            names = [node.attr]
            base = node.value
            while isinstance(base, ast.Attribute):
                names.append(base.attr)
                base = base.value
            if not (isinstance(base, ast.Name) and base.id in roots):
                raise ValueError(f"unknown name {ast.unparse(node)} (torch names: nn.*, th.*)")
            obj = roots[base.id]
            for name in reversed(names):
                if not hasattr(obj, name):
                    raise ValueError(f"unknown name {ast.unparse(node)}")
                obj = getattr(obj, name)
            return obj
        if isinstance(node, ast.List):
            return [value(e) for e in node.elts]
        if isinstance(node, ast.Tuple):
            return tuple(value(e) for e in node.elts)
        if isinstance(node, ast.Dict):
            if any(k is None for k in node.keys):
                raise ValueError("{**...} is not supported")
            return {value(k): value(v) for k, v in zip(node.keys, node.values, strict=True)}
        return ast.literal_eval(node)

    return value(ast.parse(text, mode="eval").body)


def _schedule(text: Any) -> Any:
    """rl-zoo3's ``lin_<value>``: linear from ``value`` to 0 over the run; numbers pass."""
    if not isinstance(text, str):
        return text
    from stable_baselines3.common.utils import LinearSchedule

    kind, _, start = text.partition("_")
    if kind != "lin":
        raise ValueError(f"expected a number or lin_<value>, got {text!r}")
    return LinearSchedule(float(start), 0.0, 1.0)


def parse_hyperparams(hp: dict[str, Any], where: str) -> dict[str, Any]:
    """An rl-zoo3 entry as SB3 takes it: Python-source values evaluated, ``lin_`` schedules.

    ``where`` (``"FILE: ENV_ID"``) names the entry in errors. Refuses the rl-zoo3 keys this
    trainer does not implement.
    """
    hp = dict(hp)
    for key in _UNSUPPORTED_KEYS:
        if key in hp:
            raise InputError(f"{where}.{key}: not supported by uav-spline train (python -m "
                             "rl_zoo3.train implements it)")
    for key, parse in [(k, _python_value) for k in _SOURCE_KEYS] + [
        (k, _schedule) for k in _SCHEDULE_KEYS
    ]:
        if key in hp:
            try:
                hp[key] = parse(hp[key])
            except (SyntaxError, ValueError, TypeError) as exc:
                raise InputError(f"{where}.{key}: cannot parse {hp[key]!r} ({exc})") from None
    if isinstance(hp.get("train_freq"), list):
        hp["train_freq"] = tuple(hp["train_freq"])  # [1, "episode"]: SB3 takes a tuple
    for key in ("normalize", "policy_kwargs", "env_kwargs", "replay_buffer_kwargs"):
        allowed = (dict, bool) if key == "normalize" else (dict,)
        if key in hp and not isinstance(hp[key], allowed):
            raise InputError(f"{where}.{key}: expected a mapping, got {hp[key]!r}")
    return hp


def _recordable(raw: dict[str, Any], parsed: dict[str, Any]) -> dict[str, Any]:
    """The entry for ``config.json``: parsed values where JSON holds them (so ``load_policy``
    reads ``normalize`` and ``env_kwargs`` without this parser), else as written
    (``"lin_3e-4"``, ``"dict(activation_fn=nn.ReLU)"``)."""
    out = {}
    for key, value in parsed.items():
        try:
            out[key] = json.loads(json.dumps(value))
        except (TypeError, ValueError):
            out[key] = raw[key]
    return out


def _recorded(out: Path) -> dict[str, Any] | None:
    """The ``config.json`` of the run in ``out``, or None when it has none.

    Raises
    ------
    InputError
        When it is there but unreadable or not an object.
    """
    from agents.learned import read_run_config
    from agents.registry import SolverUnavailable

    path = out / "config.json"
    if not path.exists():
        return None
    try:
        return read_run_config(path)
    except SolverUnavailable as exc:
        # Resuming without it would skip the checks that the run is the one asked for.
        raise InputError(str(exc)) from None


def load_hyperparams(algo: str, env_id: str, path: Path | None = None) -> dict[str, Any]:
    """The rl-zoo3 entry for ``env_id`` in ``path`` (default ``hyperparams/<algo>.yml``).

    Returns
    -------
    dict
        The entry as SB3 takes it (:func:`parse_hyperparams`).
    """
    path = path or HYPERPARAMS_DIR / f"{algo}.yml"
    return parse_hyperparams(_read_entry(path, env_id), f"{path}: {env_id}")


def _read_entry(path: Path, env_id: str) -> dict[str, Any]:
    """The entry for ``env_id`` in the YAML file ``path``, as written."""
    import yaml

    try:
        table = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        # One line: PyYAML's messages quote the offending line under a caret.
        reason = " ".join(str(exc).split())
        raise InputError(f"{path}: cannot read hyperparameters ({reason})") from None
    if not isinstance(table, dict):
        raise InputError(f"{path}: expected a mapping of environment ids to hyperparameters")
    if env_id not in table:
        raise InputError(f"{path}: no entry for {env_id!r}; entries: {', '.join(table)}")
    if not isinstance(table[env_id], dict):
        raise InputError(f"{path}: {env_id}: expected a mapping of hyperparameters")
    return dict(table[env_id])


def _check_constructor_keys(algo_cls, hp: dict[str, Any], path: Path | None) -> None:
    """Refuse hyperparameters the algorithm does not take, before anything is written."""
    import inspect

    accepted = set(inspect.signature(algo_cls.__init__).parameters)
    unknown = sorted(k for k in hp if k not in _ZOO_KEYS and k not in accepted)
    if unknown:
        raise InputError(
            f"{path or 'hyperparameters'}: {algo_cls.__name__} takes no {', '.join(unknown)}"
        )


def _check_values(algo_cls, hp: dict[str, Any], where: str) -> dict[str, Any]:
    """Refuse hyperparameters of the wrong type or range, before anything is written;
    ``where`` (``"FILE: ENV_ID"``) names the entry in errors.

    A key's type is its constructor default's: a bool, an int (a whole float such as YAML's
    ``!!float 1e6`` is taken, as an int) or a float (``max_grad_norm`` may be ``.inf``;
    SAC's ``ent_coef`` may also be ``"auto"`` or ``"auto_<value>"``); ``train_freq`` is
    SB3's to check (``n`` or ``[n, "episode"]``). :data:`_RANGES` bounds the values SB3
    would only trip over inside ``learn``, and ``policy_kwargs.net_arch`` must list
    positive layer sizes.

    Returns
    -------
    dict
        ``hp`` with whole floats of integer keys as ints.
    """
    import inspect
    from numbers import Integral, Real

    hp = dict(hp)
    params = inspect.signature(algo_cls.__init__).parameters
    for key, value in hp.items():
        if key in _ZOO_KEYS or key in _SCHEDULE_KEYS or key not in params or key == "train_freq":
            continue
        default = params[key].default
        if key == "ent_coef" and isinstance(default, str) and isinstance(value, str):
            if not value.startswith("auto"):  # SAC: learned ("auto") or fixed
                raise InputError(f"{where}.{key}: expected a number or auto[_<value>], "
                                 f"got {value!r}")
            continue
        number = isinstance(value, Real) and not isinstance(value, bool)
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise InputError(f"{where}.{key}: expected true or false, got {value!r}")
            continue
        if isinstance(default, Integral):
            whole = number and (isinstance(value, Integral) or (
                math.isfinite(value) and float(value).is_integer()))
            if not whole:
                raise InputError(f"{where}.{key}: expected an integer, got {value!r}")
            hp[key] = value = int(value)
            if abs(value) >= 2**63:  # numpy and torch take sizes as 64-bit integers
                raise InputError(f"{where}.{key}: must be below 2**63 in size, got an integer "
                                 f"of {len(str(abs(value)))} digits")
        elif isinstance(default, Real) or key == "ent_coef":
            try:  # a huge int overflows a float
                finite = number and (math.isfinite(value) or key == "max_grad_norm")
            except OverflowError:
                finite = False
            if not finite:
                raise InputError(f"{where}.{key}: expected a number, got {value!r}")
        else:
            continue
        low, high = _RANGES.get(key, (-math.inf, math.inf))
        if not low <= value <= high:
            bound = f">= {low:g}" + (f" and <= {high:g}" if high < math.inf else "")
            raise InputError(f"{where}.{key}: must be {bound}, got {value!r}")
    kwargs = hp.get("policy_kwargs")
    arch = kwargs.get("net_arch") if isinstance(kwargs, dict) else None
    if isinstance(arch, list) and len(arch) == 1 and isinstance(arch[0], dict):
        arch = arch[0]  # SB3's older [dict(pi=..., vf=...)], still taken (with a warning)
    layers = list(arch.values()) if isinstance(arch, dict) else [arch]
    for sizes in layers if arch is not None else ():
        if not (isinstance(sizes, list | tuple) and all(
                isinstance(n, Integral) and not isinstance(n, bool) and n > 0 for n in sizes)):
            raise InputError(f"{where}.policy_kwargs: net_arch must list layer sizes > 0, got "
                             f"{arch!r}")
    return hp


def _check_env_kwargs(env_id: str, hp: dict[str, Any], split: str, where: str) -> None:
    """Build one env with the entry's ``env_kwargs`` in this process, so that a bad one is
    refused in one line (in a ``SubprocVecEnv`` worker it would end the run); ``where`` as
    :func:`_check_values`."""
    import gymnasium

    kwargs = {**hp.get("env_kwargs", {}), "split": split}
    try:
        env = gymnasium.make(f"uav_spline_env:{env_id}", **kwargs)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{where}.env_kwargs: {exc}") from None
    env.close()


def _training_split(hp: dict[str, Any], path: Path | None) -> str:
    """The bank the training envs draw from: ``env_kwargs``' ``split``, else ``"train"``
    (any split but the test one, which the evaluation uses)."""
    from uav_spline_env.scenarios import SPLITS

    split = hp.get("env_kwargs", {}).get("split", "train")
    valid = sorted(s for s in SPLITS if s != "test")
    if split not in valid:
        raise InputError(f"{path or 'hyperparameters'}: env_kwargs.split: {split!r} is not a "
                         f"training split ({', '.join(valid)})")
    return split


def latest_checkpoint(out: Path) -> tuple[Path, Path, int] | None:
    """Newest checkpoint in ``out/checkpoints``: ``(model.zip, vecnormalize.pkl, steps)``."""
    from agents.learned import CHECKPOINT_NAME

    best = None
    for f in (out / "checkpoints").glob("model_*_steps.zip"):
        m = CHECKPOINT_NAME.fullmatch(f.name)
        if m and (best is None or int(m.group(1)) > best[2]):
            stats = f.with_name(f"model_vecnormalize_{m.group(1)}_steps.pkl")
            if stats.exists():
                best = (f, stats, int(m.group(1)))
    return best


def _make_envs(cfg: TrainConfig, hp: dict[str, Any], split: str, n_envs: int, seed: int):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    import uav_spline_env  # noqa: F401 - registers the ids
    from training.callbacks import CycleBank

    kwargs = {**hp.get("env_kwargs", {}), "split": split}
    wrapper = None
    if split == "test":
        # A fixed evaluation bank, planned once and gone through in full at every evaluation.
        kwargs["bank_size"] = cfg.eval_episodes
        wrapper = CycleBank
    vec_cls = SubprocVecEnv if n_envs > 1 and cfg.vec_env == "subproc" else DummyVecEnv
    if vec_cls is SubprocVecEnv:
        # Stops are the trainer's to handle (checkpoint, then close the workers).
        wrapper = functools.partial(_in_worker, wrapper)
    return make_vec_env(
        f"uav_spline_env:{cfg.env_id}",
        n_envs=n_envs,
        seed=seed,
        env_kwargs=kwargs,
        vec_env_cls=vec_cls,
        wrapper_class=wrapper,
    )


def _in_worker(wrapper, env):
    """A ``SubprocVecEnv`` worker's env: stop signals ignored, then ``wrapper`` if any."""
    env = ignore_stop_signals(env)
    return wrapper(env) if wrapper is not None else env


def train(cfg: TrainConfig, resume: bool = False) -> Path:
    """Train (or resume) and return the path of the final model.

    Ctrl-C or SIGTERM stops learning, saves a checkpoint (with the normalisation statistics)
    and returns; ``resume=True`` continues from the newest checkpoint with its timestep count,
    learning-rate schedule position and statistics.
    """
    import torch
    from stable_baselines3.common.callbacks import CallbackList, EvalCallback
    from stable_baselines3.common.vec_env import VecNormalize

    from training.callbacks import (
        Checkpoints,
        evaluation_episodes,
        replay_buffer_path,
        restore_evaluations,
    )

    algo_cls = _algo_class(cfg.algo)
    out = Path(cfg.out)
    check_output(out, "--out", folder=True)
    recorded = _recorded(out) if resume else None
    for key, flag in (("env_id", "--env"), ("algo", "--algo")):
        if recorded is not None and recorded.get(key, getattr(cfg, key)) != getattr(cfg, key):
            raise InputError(f"{flag}: {out} was trained with {flag} {recorded[key]}; "
                             "resume it with that")
    hp_path = cfg.hyperparams or HYPERPARAMS_DIR / f"{cfg.algo}.yml"
    hp_file = str(hp_path)
    before = recorded.get("hyperparams") if recorded is not None else None
    if isinstance(before, dict):
        # The model keeps its saved hyperparameters; its envs and statistics must match them.
        raw, hp = _resumed_hyperparams(out, before, hp_path, cfg.env_id)
        hp_file = str(recorded.get("hyperparams_file", hp_file))
        hp_path = out / "config.json"
        where = f"{hp_path}: hyperparams"  # what the messages call the entry
    else:
        raw = _read_entry(hp_path, cfg.env_id)
        where = f"{hp_path}: {cfg.env_id}"
        hp = parse_hyperparams(raw, where)
    _check_constructor_keys(algo_cls, hp, hp_path)
    hp = _check_values(algo_cls, hp, where)
    split = _training_split(hp, hp_path)
    _check_env_kwargs(cfg.env_id, hp, split, where)
    record = _recordable(raw, hp)
    # Small MLPs: one thread is fastest and leaves the other cores to the env workers.
    torch.set_num_threads(1)
    previous = latest_checkpoint(out) if resume else None
    if resume and previous is None and (out / "model.zip").exists():
        previous = (out / "model.zip", out / "vecnormalize.pkl", -1)
    if resume and previous is None:
        # Before anything is created: a mistyped --out leaves no folder behind.
        raise InputError(f"--resume: no checkpoint in {out}")
    if previous is not None and not previous[1].exists():
        raise InputError(f"--resume: {previous[0]} has no normalisation statistics beside it "
                         f"({previous[1].name})")
    if previous is not None:
        episodes = evaluation_episodes(out / "eval" / "evaluations.npz")
        if episodes is not None and episodes != cfg.eval_episodes:
            # The evaluation bank is --eval-episodes scenarios: another size, another bank.
            raise InputError(f"--eval-episodes: {out} was evaluated on {episodes} episodes; "
                             f"resume it with --eval-episodes {episodes}")
    if not resume and ((out / "model.zip").exists() or latest_checkpoint(out) is not None):
        # A fresh run would mix its checkpoints with the old run's, and --resume pick theirs.
        raise InputError(f"--out: {out} already holds a training run; pass --resume to "
                         "continue it, or choose another folder")
    norm = hp.get("normalize", False)
    norm_kwargs = dict(norm) if isinstance(norm, dict) else {"norm_obs": norm, "norm_reward": norm}
    # As rl-zoo3: the return normaliser discounts with the algorithm's gamma; a gamma among
    # the VecNormalize kwargs counts only when the algorithm sets none.
    norm_gamma = norm_kwargs.pop("gamma", 0.99)
    gamma = float(hp.get("gamma", norm_gamma))

    venv = _make_envs(cfg, hp, split, cfg.n_envs, cfg.seed)
    eval_env = _make_envs(cfg, hp, "test", 1, cfg.seed + 10_000)
    eval_env = VecNormalize(
        eval_env,
        training=False,
        norm_obs=norm_kwargs.get("norm_obs", True),
        norm_reward=False,
        gamma=gamma,
    )
    if previous is not None:
        model_path, stats_path, _ = previous
        loading = stats_path
        try:
            venv = VecNormalize.load(str(stats_path), venv)
            venv.training = True
            loading = model_path
            model = algo_cls.load(
                str(model_path), env=venv, device="cpu", tensorboard_log=str(out / "tb")
            )
        except Exception as exc:  # noqa: BLE001 - SB3 raises anything from zip, torch or pickle
            venv.close()
            eval_env.close()
            reason = " ".join(f"{type(exc).__name__}: {exc}".split())
            raise InputError(f"--resume: {loading}: cannot load ({reason})") from None
        # A fresh stream of scenarios and action noise: the saved seed would replay the
        # episodes the run has already learned from.
        model.set_random_seed(cfg.seed + model.num_timesteps)
        if hasattr(model, "replay_buffer"):
            buffer = replay_buffer_path(model_path, model.num_timesteps)
            if buffer.exists():
                model.load_replay_buffer(str(buffer))
            else:
                logger.warning("no replay buffer beside %s: it starts empty", model_path)
        logger.info("resumed from %s at %d steps", model_path, model.num_timesteps)
    else:
        ctor = {k: v for k, v in hp.items() if k not in _ZOO_KEYS}
        try:
            venv = VecNormalize(venv, gamma=gamma, **norm_kwargs)
            model = algo_cls(
                hp.get("policy", "MlpPolicy"),
                venv,
                seed=cfg.seed,
                verbose=0,
                device="cpu",
                tensorboard_log=str(out / "tb"),
                **ctor,
            )
        except (TypeError, ValueError, AssertionError) as exc:
            # A value of the wrong type or range in the user's file; nothing written yet.
            venv.close()
            eval_env.close()
            raise InputError(f"{hp_path}: {cfg.env_id}: {type(exc).__name__}: {exc}") from None
    done = model.num_timesteps
    remaining = cfg.timesteps - done
    if remaining <= 0:
        logger.warning("%s is already at %d >= --timesteps %d steps; nothing to do", out, done,
                       cfg.timesteps)
        venv.close()
        eval_env.close()
        if _final_steps(out, recorded) != done:
            # A checkpoint at or past the target, newer than the final model: it becomes it.
            _save_final(model, venv, out)
            _write_config(out, cfg, record, hp_file, resumed_at=done, num_timesteps=done)
        return out / "model.zip"
    out.mkdir(parents=True, exist_ok=True)
    _write_config(out, cfg, record, hp_file, resumed_at=done if previous else None)

    off_policy = hasattr(model, "replay_buffer")
    every = max(cfg.checkpoint_freq // cfg.n_envs, 1)
    evaluation = EvalCallback(
        eval_env,
        n_eval_episodes=cfg.eval_episodes,
        eval_freq=max(cfg.eval_freq // cfg.n_envs, 1),
        log_path=str(out / "eval"),
        best_model_save_path=str(out / "best"),
        deterministic=True,
        verbose=0,
    )
    if previous is not None:
        restore_evaluations(evaluation, out / "eval" / "evaluations.npz", done)
    callbacks = CallbackList(
        [
            Checkpoints(
                every,
                str(out / "checkpoints"),
                name_prefix="model",
                save_vecnormalize=True,
                save_replay_buffer=off_policy,
            ),
            evaluation,
        ]
    )

    t0 = time.perf_counter()
    interrupted = False
    try:
        with sigterm_as_interrupt():
            model.learn(
                total_timesteps=remaining,
                callback=callbacks,
                reset_num_timesteps=False,
                tb_log_name=cfg.algo,
                progress_bar=cfg.progress_bar,
            )
    except KeyboardInterrupt:
        interrupted = True
        _save_checkpoint(model, venv, out / "checkpoints")
        logger.warning("interrupted at %d steps; checkpoint saved, continue with --resume",
                       model.num_timesteps)
        raise
    finally:
        wall = time.perf_counter() - t0
        logger.info(
            "learned %d steps in %.1f s (%.0f steps/s)",
            model.num_timesteps - done,
            wall,
            (model.num_timesteps - done) / max(wall, 1e-9),
        )
        if interrupted:
            stop_workers(venv)
        venv.close()
        eval_env.close()
    _save_final(model, venv, out)
    _write_config(
        out,
        cfg,
        record,
        hp_file,
        resumed_at=done if previous else None,
        wall_time_s=wall,
        steps_per_s=(model.num_timesteps - done) / max(wall, 1e-9),
        num_timesteps=model.num_timesteps,
    )
    return out / "model.zip"


def _save_checkpoint(model, venv, folder: Path) -> None:
    """The model at its current step count as a checkpoint (what ``--resume`` picks up), with
    its statistics and, off-policy, the replay buffer."""
    from training.callbacks import prune_replay_buffers, replay_buffer_path

    steps = model.num_timesteps
    folder.mkdir(parents=True, exist_ok=True)
    model.save(str(folder / f"model_{steps}_steps.zip"))
    venv.save(str(folder / f"model_vecnormalize_{steps}_steps.pkl"))
    if hasattr(model, "replay_buffer"):
        model.save_replay_buffer(str(replay_buffer_path(folder / "model.zip", steps)))
        prune_replay_buffers(folder, steps)


def _final_steps(out: Path, recorded: dict[str, Any] | None) -> int | None:
    """Step count of the run's final ``model.zip`` per its ``config.json`` (``recorded``;
    None: no model)."""
    steps = recorded.get("num_timesteps") if recorded is not None else None
    return steps if (out / "model.zip").exists() and isinstance(steps, int) else None


def _save_final(model, venv, out: Path) -> None:
    """``model.zip`` and its statistics, and a checkpoint of it: a run shorter than
    ``--checkpoint-freq`` has no other for ``--resume`` to continue from."""
    model.save(str(out / "model.zip"))
    venv.save(str(out / "vecnormalize.pkl"))
    _save_checkpoint(model, venv, out / "checkpoints")


def _resumed_hyperparams(
    out: Path, before: dict[str, Any], hp_path: Path, env_id: str
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The hyperparameters a resumed run continues with, as recorded and parsed: those in its
    ``config.json`` (``before``), with a warning when ``hp_path`` now says otherwise (a file
    that is gone or unreadable is not needed)."""
    ignore = {"n_envs", "n_timesteps"}
    entry = {k: v for k, v in before.items() if k not in ignore}
    hp = parse_hyperparams(entry, f"{out / 'config.json'}: hyperparams")
    try:
        raw_now = _read_entry(hp_path, env_id)
        now = _recordable(raw_now, parse_hyperparams(raw_now, f"{hp_path}: {env_id}"))
    except InputError as exc:
        logger.info("resuming with the recorded hyperparameters (%s)", exc)
        return entry, hp
    changed = sorted(k for k in set(entry) | set(now)
                     if k not in ignore and entry.get(k) != now.get(k))
    if changed:
        logger.warning("%s now differs from the run in %s in %s; the resumed run keeps what it "
                       "was trained with", hp_path, out, ", ".join(changed))
    return entry, hp


def _write_config(
    out: Path, cfg: TrainConfig, record: dict[str, Any], hp_file: str, **extra: Any
) -> None:
    """``config.json``: the CLI arguments, the hyperparameters as run (``record``, from
    :func:`_recordable`, first read from ``hp_file``) and the versions, plus ``extra`` (step
    counts, wall time)."""
    from importlib.metadata import PackageNotFoundError, version

    import gymnasium
    import stable_baselines3
    import torch

    from uav_spline_env.solution import write_json_atomic

    try:
        package = version("uav-spline-env")
    except PackageNotFoundError:
        package = None
    data = {
        "algo": cfg.algo,
        "env_id": cfg.env_id,
        "timesteps": cfg.timesteps,
        "seed": cfg.seed,
        "n_envs": cfg.n_envs,
        "vec_env": cfg.vec_env,
        "eval_freq": cfg.eval_freq,
        "checkpoint_freq": cfg.checkpoint_freq,
        "eval_episodes": cfg.eval_episodes,
        "progress_bar": cfg.progress_bar,
        "hyperparams_file": hp_file,
        # As run: the CLI's --n-envs and --timesteps take the place of rl-zoo3's keys.
        "hyperparams": {**record, "n_envs": cfg.n_envs, "n_timesteps": cfg.timesteps},
        "versions": {
            "python": platform.python_version(),
            "uav_spline_env": package,
            "torch": torch.__version__,
            "stable_baselines3": stable_baselines3.__version__,
            "gymnasium": gymnasium.__version__,
        },
        **extra,
    }
    write_json_atomic(out / "config.json", data)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--algo", default="ppo", help="ppo or sac (default ppo)")
    p.add_argument("--env", dest="env_id", default="UavSplinePlace-v0", help="environment id")
    p.add_argument(
        "--timesteps", type=int, default=2048, help="total steps to reach (default 2048)"
    )
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument("--n-envs", type=int, default=2, help="parallel environments (default 2)")
    p.add_argument("--out", type=Path, default=Path("runs/train"), help="output folder")
    p.add_argument("--resume", action="store_true", help="continue from the newest checkpoint")
    p.add_argument("--eval-freq", type=positive_int, default=10_000,
                   help="steps between evaluations")
    p.add_argument("--checkpoint-freq", type=positive_int, default=10_000,
                   help="steps between checkpoints")
    p.add_argument("--eval-episodes", type=positive_int, default=32)
    p.add_argument("--hyperparams", type=Path, default=None, help="rl-zoo3 YAML file")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--vec-env", choices=("subproc", "dummy"), default="subproc",
                   help="SubprocVecEnv (default) or DummyVecEnv for the training envs")


def run(args: argparse.Namespace) -> int:
    if args.timesteps <= 0 or args.n_envs <= 0:
        raise InputError("--timesteps and --n-envs must be positive")
    import gymnasium

    import uav_spline_env  # noqa: F401

    if args.env_id not in gymnasium.registry:
        raise InputError(f"--env: {args.env_id!r} is not a registered environment")
    from uav_spline_env.scenarios import SPLITS

    if args.eval_episodes > len(SPLITS["test"]):  # the evaluation bank is drawn from it
        raise InputError(f"--eval-episodes: at most {len(SPLITS['test'])} (the test split's "
                         f"scenarios), got {args.eval_episodes}")
    cfg = TrainConfig(
        algo=args.algo,
        env_id=args.env_id,
        timesteps=args.timesteps,
        seed=args.seed,
        n_envs=args.n_envs,
        out=args.out,
        eval_freq=args.eval_freq,
        checkpoint_freq=args.checkpoint_freq,
        eval_episodes=args.eval_episodes,
        hyperparams=args.hyperparams,
        progress_bar=not args.no_progress,
        vec_env=args.vec_env,
    )
    _algo_class(cfg.algo)
    path = train(cfg, resume=args.resume)
    print(f"model: {path}")
    return 0

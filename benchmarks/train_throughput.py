"""Environment steps per second inside SB3 ``learn`` (PPO, the project's hyperparameters).

Measures, in the same run and interleaved (the best of ``--rounds`` rounds each), the
training setups of ``uav-spline train`` (``SubprocVecEnv`` with 2 workers, its default; 8 envs
in one process, ``--n-envs 8 --vec-env dummy``, as the shipped policy was trained; 8 workers;
all with ``VecNormalize``) against the plain baseline of one environment in a
``DummyVecEnv``, all with the hyperparameters of ``hyperparams/ppo.yml``. Planning is warmed
first so that only stepping and learning are timed.

Run: ``python benchmarks/train_throughput.py [--env UavSplinePlace-v0] [--steps 8192]
[--rounds 3]`` (about 5 minutes)
"""

from __future__ import annotations

import argparse
import time

from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

import uav_spline_env  # noqa: F401 - registers the ids
from training.train import _ZOO_KEYS, load_hyperparams


def _setup(env_id: str, n_envs: int, hp: dict, subproc: bool) -> PPO:
    """A PPO model on ``n_envs`` envs, warmed up: workers started, the whole bank prepared."""
    venv = make_vec_env(f"uav_spline_env:{env_id}", n_envs=n_envs, seed=0,
                        env_kwargs=hp.get("env_kwargs", {}),
                        vec_env_cls=SubprocVecEnv if subproc else DummyVecEnv)
    norm = hp.get("normalize", {})
    venv = VecNormalize(venv, **(norm if isinstance(norm, dict) else {}))
    ctor = {k: v for k, v in hp.items() if k not in _ZOO_KEYS}
    model = PPO(hp.get("policy", "MlpPolicy"), venv, seed=0, device="cpu", verbose=0, **ctor)
    model.set_logger(Logger(folder=None, output_formats=[]))  # no SB3-* folder in /tmp
    model.learn(total_timesteps=max(ctor["n_steps"] * n_envs, 8 * hp["env_kwargs"]["bank_size"]))
    return model


def _rate(model: PPO, steps: int) -> float:
    """Env steps per second of one more ``learn`` of ``steps`` steps."""
    done, t0 = model.num_timesteps, time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    wall = time.perf_counter() - t0
    # learn collects whole rollouts (n_steps x n_envs), which can exceed ``steps``.
    return (model.num_timesteps - done) / wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="UavSplinePlace-v0")
    ap.add_argument("--steps", type=int, default=8192)
    ap.add_argument("--rounds", type=int, default=3,
                    help="timed rounds, the setups interleaved in each; the best is kept")
    ap.add_argument("--bank-size", type=int, default=64,
                    help="scenario bank of the measured envs (small, so the warm-up prepares "
                         "all of it and the steady state is timed)")
    args = ap.parse_args()
    hp = load_hyperparams("ppo", args.env)
    hp["env_kwargs"] = {**hp.get("env_kwargs", {}), "bank_size": args.bank_size}
    print(f"{args.env}: env steps/s inside PPO.learn ({args.steps} steps, "
          f"bank of {args.bank_size}, best of {args.rounds} interleaved rounds)")
    # The baseline, uav-spline train's default (2 workers) and the shipped policy's setting.
    setups = {
        "DummyVecEnv, 1 env (baseline)": (1, False),
        "SubprocVecEnv, 2 envs": (2, True),
        "DummyVecEnv, 8 envs": (8, False),
        "SubprocVecEnv, 8 envs": (8, True),
    }
    models = {name: _setup(args.env, k, hp, subproc) for name, (k, subproc) in setups.items()}
    best = dict.fromkeys(models, 0.0)
    for _ in range(args.rounds):
        for name, model in models.items():
            best[name] = max(best[name], _rate(model, args.steps))
    base = best["DummyVecEnv, 1 env (baseline)"]
    for name, rate in best.items():
        print(f"  {name:31s}{rate:8.0f} steps/s   x{rate / base:.2f}")
    for model in models.values():
        model.get_env().close()


if __name__ == "__main__":
    main()

"""Environment steps per second inside SB3 ``learn`` (PPO, the project's hyperparameters).

Measures, in the same run, the training setups of ``uav-spline train`` (``SubprocVecEnv``
with 2 workers, its default; 8 envs in one process, ``--n-envs 8 --vec-env dummy``, as the
shipped policy was trained; 8 workers; all with ``VecNormalize``) against the plain baseline
of one environment in a ``DummyVecEnv``, all with the hyperparameters of
``hyperparams/ppo.yml``. Planning is warmed
first so that only stepping and learning are timed.

Run: ``python benchmarks/train_throughput.py [--env UavSplinePlace-v0] [--steps 8192]``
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


def _rate(env_id: str, n_envs: int, steps: int, hp: dict, subproc: bool) -> float:
    venv = make_vec_env(f"uav_spline_env:{env_id}", n_envs=n_envs, seed=0,
                        env_kwargs=hp.get("env_kwargs", {}),
                        vec_env_cls=SubprocVecEnv if subproc else DummyVecEnv)
    norm = hp.get("normalize", {})
    venv = VecNormalize(venv, **(norm if isinstance(norm, dict) else {}))
    ctor = {k: v for k, v in hp.items() if k not in _ZOO_KEYS}
    model = PPO(hp.get("policy", "MlpPolicy"), venv, seed=0, device="cpu", verbose=0, **ctor)
    model.set_logger(Logger(folder=None, output_formats=[]))  # no SB3-* folder in /tmp
    # Warm-up: workers up, the whole bank prepared (planned, fitted, featurised).
    model.learn(total_timesteps=max(ctor["n_steps"] * n_envs, 8 * hp["env_kwargs"]["bank_size"]))
    done, t0 = model.num_timesteps, time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    wall = time.perf_counter() - t0
    venv.close()
    # learn collects whole rollouts (n_steps x n_envs), which can exceed ``steps``.
    return (model.num_timesteps - done) / wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="UavSplinePlace-v0")
    ap.add_argument("--steps", type=int, default=8192)
    ap.add_argument("--bank-size", type=int, default=64,
                    help="scenario bank of the measured envs (small, so the warm-up prepares "
                         "all of it and the steady state is timed)")
    args = ap.parse_args()
    hp = load_hyperparams("ppo", args.env)
    hp["env_kwargs"] = {**hp.get("env_kwargs", {}), "bank_size": args.bank_size}
    print(f"{args.env}: env steps/s inside PPO.learn ({args.steps} steps, "
          f"bank of {args.bank_size})")
    base = _rate(args.env, 1, args.steps, hp, subproc=False)
    print(f"  DummyVecEnv, 1 env (baseline)  {base:8.0f} steps/s")
    # uav-spline train's default (2 workers) and the shipped policy's setting (8, dummy).
    for k, subproc in ((2, True), (8, False), (8, True)):
        rate = _rate(args.env, k, args.steps, hp, subproc=subproc)
        kind = "SubprocVecEnv" if subproc else "DummyVecEnv"
        print(f"  {kind}, {k} envs{' ' * (14 - len(kind))}{rate:8.0f} steps/s   x{rate / base:.2f}")


if __name__ == "__main__":
    main()

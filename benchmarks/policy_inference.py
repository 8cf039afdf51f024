"""Time one policy inference (batch size 1) of the shipped policies: numpy actor against torch.

The learned solvers call the policy on one observation at a time (``ppo`` once per problem,
``ppo-refine-env`` once per step), where torch's per-call and threading overheads dominate.
``agents.learned.numpy_actor`` runs the same MLP as numpy matmuls. Prints, per shipped policy,
the time per inference of

* ``torch``          - ``policy.get_distribution`` with torch's default thread count;
* ``torch 1 thread`` - the same with ``torch.set_num_threads(1)``;
* ``numpy``          - the numpy actor (the default),

and the largest difference of the mean actions (they agree to float32 rounding). Times are the
minimum over repeats (the machine is noisy); ratios are what to compare.

Run: ``python benchmarks/policy_inference.py``
"""

from __future__ import annotations

import dataclasses
import timeit

import numpy as np
import torch

from agents.learned import DEFAULT_POLICY_DIR, DEFAULT_REFINE_POLICY_DIR, load_policy


def _per_call_us(fn, number: int = 500, repeat: int = 5) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def main() -> None:
    threads = torch.get_num_threads()
    for model_dir in (DEFAULT_POLICY_DIR, DEFAULT_REFINE_POLICY_DIR):
        policy = load_policy(model_dir)
        with_torch = dataclasses.replace(policy, actor=None)
        obs = np.random.default_rng(0).uniform(-1, 1, policy.obs_mean.shape).astype(np.float32)
        diff = np.abs(policy.action_distribution(obs)[0] - with_torch.action_distribution(obs)[0])
        torch.set_num_threads(threads)
        t_torch = _per_call_us(lambda p=with_torch, o=obs: p.action_distribution(o))
        torch.set_num_threads(1)
        t_torch1 = _per_call_us(lambda p=with_torch, o=obs: p.action_distribution(o))
        torch.set_num_threads(threads)
        t_numpy = _per_call_us(lambda p=policy, o=obs: p.action_distribution(o))
        print(f"{model_dir.name} ({policy.env_id}, {obs.size} observations)")
        print(f"  torch ({threads} threads)  {t_torch:8.1f} us   {t_torch / t_numpy:5.1f}x numpy")
        print(f"  torch (1 thread)   {t_torch1:8.1f} us   {t_torch1 / t_numpy:5.1f}x numpy")
        print(f"  numpy              {t_numpy:8.1f} us   max |mean difference| {diff.max():.1e}")


if __name__ == "__main__":
    main()

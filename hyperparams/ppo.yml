# PPO hyperparameters in rl-zoo3 format, keyed by the registered environment ids.
# Read by `uav-spline train --algo ppo` and by
#   python -m rl_zoo3.train --algo ppo --env UavSplinePlace-v0 --gym-packages uav_spline_env \
#     --conf-file hyperparams/ppo.yml
UavSplinePlace-v0:
  n_envs: 8
  n_timesteps: !!float 1.6e6
  policy: 'MlpPolicy'
  # alpha 2.5: GA-optimised knot gaps differ from chord-length ones by up to e^2.5.
  # 4096 training scenarios (their plans ship in uav_spline_env/data/plans.npz).
  env_kwargs: {bank_size: 4096, alpha: 2.5}
  normalize: "dict(norm_obs=True, norm_reward=False)"
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.0)"

UavSpline-v0:
  # The closed-loop knot refiner of `ppo-refine-env` (agents/policies/ppo_refine_env/).
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  env_kwargs: {bank_size: 4096}
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.0)"

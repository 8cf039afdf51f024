# SAC hyperparameters in rl-zoo3 format, keyed by the registered environment ids.
UavSplinePlace-v0:
  n_envs: 1
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: !!float 3e-4
  buffer_size: 100000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  policy_kwargs: "dict(net_arch=[64, 64])"

UavSpline-v0:
  n_envs: 1
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=True)"
  learning_rate: !!float 3e-4
  buffer_size: 100000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.98
  policy_kwargs: "dict(net_arch=[64, 64])"

# TQC hyperparameters for the softrigid envs (sb3-contrib), in rl-baselines3-zoo's format (see
# ppo.yml). The zoo's TQC defaults for continuous control with small networks for a CPU (a TQC
# gradient step of 64x64 costs about 1.6 SAC 64x64 steps here: 5 quantile critics of 25
# quantiles). NOT TUNED on these envs: no TQC run fitted this session's budget (docs/rl.md).
default: &default
  n_envs: 4
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  normalize: true
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 2
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: "dict(net_arch=[64, 64], n_critics=2)"
  env_kwargs:
    random_target: true
    random_start: true
  env_wrapper:
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0

softrigid/Finger-v0:
  <<: *default

softrigid/Flipper-v0:
  <<: *default

softrigid/Testbed-v0:
  <<: *default

softrigid/TestbedForce-v0:
  <<: *default

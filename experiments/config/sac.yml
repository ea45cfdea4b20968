# SAC hyperparameters for the softrigid envs, in rl-baselines3-zoo's format (see ppo.yml).
default: &default
  n_envs: 1
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  normalize: true
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[256, 256])"
  env_kwargs:
    random_target: true
    random_start: true
  env_wrapper:
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0

# Finger-v0: small networks for a CPU (a gradient step of 64x64 costs 0.62 of 256x256's, batch
# 256, one torch thread; docs/rl.md), 4 copies on the native vector env and 2 gradient steps per
# vector step (an update-to-data ratio of 0.5). NOT TUNED: the one run this budget allowed
# (seed 0, 30k steps, ~50 steps/s on the shared 2-core machine) was at an evaluation return of
# -7700 (pd:none: about -150); a search needs hours of this machine, see docs/rl.md.
softrigid/Finger-v0:
  <<: *default
  n_envs: 4
  learning_starts: 2000
  gradient_steps: 2
  policy_kwargs: "dict(net_arch=[64, 64])"

softrigid/Flipper-v0:
  <<: *default

softrigid/Testbed-v0:
  <<: *default

softrigid/TestbedForce-v0:
  <<: *default

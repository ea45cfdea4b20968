# TQC hyperparameters for the softrigid envs (sb3-contrib), in rl-baselines3-zoo's format (see
# ppo.yml). The default: the zoo's TQC defaults for continuous control with small networks for a
# CPU (2 critics of 25 quantiles; a gradient step of 64x64 costs 3.2-3.9 SAC 64x64 steps here,
# batch 256, one torch thread; docs/rl.md).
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

# Finger-v0: SAC's tuned settings (sac.yml's Finger entry, found by finger-sac-search and the seeds
# after it: the error observation, gamma 0.98, entropy target -4, observations normalized and
# rewards raw, 8 copies, 2 gradient steps per vector step) with 10 quantiles a critic, so a gradient
# step costs what SAC's does (11.5 ms against 10.9-13.3 ms, load 14). top_quantiles_to_drop_per_net
# 2 of 10 from experiments/sweeps/finger-tqc-search.yml (seed 0, 48k steps, final models on 20
# random targets: drop 2 0.063 rad / -28.4, drop 1 0.088 / -37.9; pd:none there 0.143 / -111).
softrigid/Finger-v0:
  <<: *default
  n_envs: 8
  n_timesteps: 64000
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_starts: 1000
  gamma: 0.98
  target_entropy: -4.0
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: "dict(net_arch=[64, 64], n_critics=2, n_quantiles=10)"
  env_wrapper:
    - softrigid.experiments.rl_wrappers.AgentObservation:
        kinds: [error]
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0

# Flipper-v0, Testbed-v0 and TestbedForce-v0: SAC's tuned entries there (sac.yml; the error
# observation on the two regulation tasks, the zoo's gamma and entropy target, rewards raw, 8 copies,
# 2 gradient steps) with 10 quantiles a critic, as on the finger; how many top quantiles to drop
# from experiments/sweeps/tqc-search.yml (seed 0, 48k steps, final models on 20 random targets,
# seeds 10000..; docs/rl.md, "The other envs"). Testbed: drop 2, 0.0165 rad / -3.57 against drop 1's
# 0.0598 / -6.73 (t0003, t0002).
softrigid/Testbed-v0: &testbed
  <<: *default
  n_envs: 8
  n_timesteps: 64000
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_starts: 1000
  gamma: 0.99
  target_entropy: auto
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: "dict(net_arch=[64, 64], n_critics=2, n_quantiles=10)"
  env_wrapper:
    - softrigid.experiments.rl_wrappers.AgentObservation:
        kinds: [error]
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0

# drop 1: 0.0151 rad / -1.05 against drop 2's 0.0218 / -1.28 (tqc-search t0000, t0001)
softrigid/Flipper-v0:
  <<: *testbed
  top_quantiles_to_drop_per_net: 1

# drop 2: force error 1.1 % / -16.1 against drop 1's 3.7 % / -17.8 (t0005, t0004).
softrigid/TestbedForce-v0:
  <<: *testbed
  env_wrapper:
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0

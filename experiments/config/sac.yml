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

# Finger-v0, tuned by experiments/sweeps/finger-sac-search.yml (single-seed screening at 48k steps,
# final models on 20 random targets; docs/rl.md, "From scratch: the SAC and TQC search"): the agent
# observes the tracking error instead of the raw target (AgentObservation, what --observation error
# writes; with the raw target SAC diverged, -31,000), a shorter horizon (gamma 0.98) and an entropy
# target of -4, below -dim(A) = -2 (0.180 rad / -97.7 against 0.222 / -130 with the default
# target). Then over seeds: with VecNormalize's reward normalization 2 of 5 seeds blew up mid-run
# (returns -1e5: the spinning finger's rewards inflate the running return variance, which never
# forgets, and crush the small rewards near the target), and learning rate 3e-4 only slowed that
# down; observations normalized, rewards raw (the zoo's habit for off-policy agents) learned on
# every seed. Small networks for a CPU (a gradient step of 64x64 costs 0.37 of 256x256's, batch
# 256, one torch thread), 8 copies on the native vector env and 2 gradient steps per vector step
# (an update-to-data ratio of 1/4; docs/rl.md).
softrigid/Finger-v0:
  <<: *default
  n_envs: 8
  n_timesteps: 64000
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_starts: 1000
  gamma: 0.98
  gradient_steps: 2
  target_entropy: -4.0
  policy_kwargs: "dict(net_arch=[64, 64])"
  env_wrapper:
    - softrigid.experiments.rl_wrappers.AgentObservation:
        kinds: [error]
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0

# Testbed-v0 (the ideal plant), tuned by experiments/sweeps/testbed-sac-search.yml (single-seed
# screening at 48k steps, final models on 20 random targets, seeds 10000..; docs/rl.md, "The other
# envs"): the error observation with the zoo's gamma and entropy target (0.0388 rad / -5.09) beat
# the finger's gamma 0.98 and entropy target -4 (0.0509 / -6.41) and the raw target (0.0631 /
# -10.1); the CPU-sized setting of the finger's entry (8 copies, 2 gradient steps of 64x64,
# observations normalized, rewards raw).
softrigid/Testbed-v0: &testbed
  <<: *default
  n_envs: 8
  n_timesteps: 64000
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_starts: 1000
  gamma: 0.99
  gradient_steps: 2
  target_entropy: auto
  policy_kwargs: "dict(net_arch=[64, 64])"
  env_wrapper:
    - softrigid.experiments.rl_wrappers.AgentObservation:
        kinds: [error]
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0

# Flipper-v0, tuned by experiments/sweeps/flipper-sac-search.yml (the same screening): the same
# winner as the testbed's, the error observation with the zoo's gamma and entropy target (0.0075
# rad / -0.85) against the finger's gamma 0.98 and entropy target -4 (0.024 / -1.35) and the raw
# target (0.010 / -1.00).
softrigid/Flipper-v0:
  <<: *testbed

# TestbedForce-v0, tuned by experiments/sweeps/testbedforce-sac-search.yml (the same screening; the
# error observation needs a joint-angle goal, which the force task has not): the zoo's gamma and
# entropy target at learning rate 1e-3 (force error 7.5 % / return -32.6) against the finger's gamma
# 0.98 and entropy target -4 (11.8 % / -36.4) and learning rate 3e-4 (46.6 % / -262).
softrigid/TestbedForce-v0:
  <<: *default
  n_envs: 8
  n_timesteps: 64000
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_starts: 1000
  gamma: 0.99
  gradient_steps: 2
  target_entropy: auto
  policy_kwargs: "dict(net_arch=[64, 64])"

# PPO hyperparameters for the softrigid envs, in rl-baselines3-zoo's format (keyed by env id, with
# a `default` entry), so the same file works with
#   python -m rl_zoo3.train --algo ppo --env softrigid/Finger-v0 --gym-packages softrigid.envs -conf THIS_FILE
# and with `softrigid train ENV_ID --algo ppo` (which reads it by default). The learner sees actions
# in [-1, 1] (RescaleAction) and random targets and starts (env_kwargs); the reward is the env's own.
default: &default
  n_envs: 16
  n_timesteps: !!float 5e5
  policy: MlpPolicy
  normalize: true
  n_steps: 256
  batch_size: 1024
  gae_lambda: 0.95
  gamma: 0.99
  n_epochs: 5
  ent_coef: 0.0
  # The torque limits are a few times the torques these robots hold (the finger: 10 N m against
  # 2.6-2.9 N m per joint on average, at most 4.8 N m: pd:feedforward's steady-state torque on 20
  # random targets, mean |tau| of each episode's last 2 s; docs/rl.md), so the exploration noise
  # starts small (std e^-2 = 0.14 of the limit) and the steps are cautious; with log_std_init=-1
  # and lin_3e-4, PPO on Finger-v0 reached a return of -320 at 60k steps and then fell apart
  # (-7900 at 180k).
  learning_rate: lin_1e-4
  clip_range: 0.1
  policy_kwargs: "dict(log_std_init=-2.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  env_kwargs:
    random_target: true
    random_start: true
  env_wrapper:
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0

# The finger's episodes are 2000 steps of 10 ms, so a longer horizon (gamma 0.995), long rollouts
# (16 x 512 steps, 10 epochs of batches of 2048) and a smaller start noise (std e^-3): the best
# checkpoint of 2M steps halved the default's error (0.22 rad against 0.49 on 20 random targets;
# docs/rl.md). PPO stays unstable here: the final model of the same run was worse (0.75 rad), so the
# agent kept is the best periodic evaluation (best_model.zip, what sb3:RUN loads).
softrigid/Finger-v0:
  <<: *default
  n_timesteps: !!float 2e6
  n_steps: 512
  batch_size: 2048
  gamma: 0.995
  n_epochs: 10
  learning_rate: lin_3e-4
  clip_range: 0.2
  policy_kwargs: "dict(log_std_init=-3.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

# Flipper-v0 and Testbed-v0, from experiments/sweeps/ppo-search.yml (single-seed screening at 200k
# steps, final models on 20 random targets, seeds 10000..; docs/rl.md, "The other envs"): the
# tracking error observed instead of the raw target, rewards raw (SAC's findings) beat the default
# on return: Flipper 0.058 rad / -5.23 against 0.103 / -12.5, Testbed 0.0154 / -3.56 against 0.0120
# / -5.11 (a lower error, a worse return: the default overshoots). On the finger they did not help
# at that budget (0.65 rad / -1124 against the entry's 0.61 / -1057), so its entry stays.
softrigid/Flipper-v0: &error
  <<: *default
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper:
    - softrigid.experiments.rl_wrappers.AgentObservation:
        kinds: [error]
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0

softrigid/Testbed-v0:
  <<: *error

# TestbedForce-v0, from experiments/sweeps/testbedforce-ppo-search.yml (the same screening): rewards
# raw gave a force error of 2.4 % / return -42.1 against 18.8 % / -74.3 with rewards normalized.
softrigid/TestbedForce-v0:
  <<: *default
  n_timesteps: !!float 5e5
  normalize: "dict(norm_obs=True, norm_reward=False)"

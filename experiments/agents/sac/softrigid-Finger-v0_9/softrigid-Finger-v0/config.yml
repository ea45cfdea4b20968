batch_size: 256
buffer_size: 300000
env_kwargs:
  random_start: true
  random_target: true
env_wrapper:
- softrigid.experiments.rl_wrappers.ResidualAction:
    base: pd:none
    scale: 1.0
- softrigid.experiments.rl_wrappers.AgentObservation:
    kinds:
    - error
- gymnasium.wrappers.RescaleAction:
    max_action: 1.0
    min_action: -1.0
gamma: 0.98
gradient_steps: 2
learning_rate: 0.001
learning_starts: 1000
n_envs: 8
n_timesteps: 128000
normalize:
  norm_obs: true
  norm_reward: false
policy: MlpPolicy
policy_kwargs: dict(net_arch=[64, 64])
target_entropy: -4.0
train_freq: 1

batch_size: 2048
clip_range: 0.2
ent_coef: 0.0
env_kwargs:
  random_start: true
  random_target: true
env_wrapper:
- gymnasium.wrappers.RescaleAction:
    max_action: 1.0
    min_action: -1.0
gae_lambda: 0.95
gamma: 0.995
learning_rate: lin_3e-4
n_envs: 16
n_epochs: 10
n_steps: 512
n_timesteps: 2000000
normalize: true
policy: MlpPolicy
policy_kwargs: dict(log_std_init=-3.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))

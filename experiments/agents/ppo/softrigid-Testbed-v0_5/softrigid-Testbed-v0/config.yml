batch_size: 1024
clip_range: 0.1
ent_coef: 0.0
env_kwargs:
  effects: testbed
  random_start: true
  random_target: true
env_wrapper:
- softrigid.experiments.rl_wrappers.ResidualAction:
    base: pd:feedback
    scale: 0.5
- softrigid.experiments.rl_wrappers.AgentObservation:
    kinds:
    - error
    - integral
- gymnasium.wrappers.RescaleAction:
    max_action: 1.0
    min_action: -1.0
gae_lambda: 0.95
gamma: 0.99
learning_rate: lin_3e-4
n_envs: 16
n_epochs: 5
n_steps: 256
n_timesteps: 400000
normalize: true
policy: MlpPolicy
policy_kwargs: dict(log_std_init=-2.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))

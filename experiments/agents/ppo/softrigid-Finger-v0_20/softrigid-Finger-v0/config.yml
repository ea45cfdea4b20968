batch_size: 1024
clip_range: 0.2
ent_coef: 0.0
env_kwargs:
  coupling: neo_hookean
  random_start: true
  random_target: true
env_wrapper:
- softrigid.experiments.rl_wrappers.ResidualAction:
    base: pd:feedforward
    controller:
      coupling: linear
    scale: 0.1
- softrigid.experiments.rl_wrappers.ErrorReward:
    weight: 2.0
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
n_epochs: 10
n_steps: 256
n_timesteps: 300000
normalize: true
policy: MlpPolicy
policy_kwargs: dict(log_std_init=-2.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))

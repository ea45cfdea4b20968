# softrigid train: the resolved configuration of this run
env_id: softrigid/Finger-v0
algo: ppo
seed: 4
device: cpu
device_requested: cpu
hyperparams_file: experiments/config/ppo.yml
hyperparams:
  n_envs: 16
  n_timesteps: 2000000.0
  policy: MlpPolicy
  normalize: true
  n_steps: 512
  batch_size: 2048
  gae_lambda: 0.95
  gamma: 0.995
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: lin_3e-4
  clip_range: 0.2
  policy_kwargs: dict(log_std_init=-3.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))
  env_kwargs:
    random_target: true
    random_start: true
  env_wrapper:
  - gymnasium.wrappers.RescaleAction:
      min_action: -1.0
      max_action: 1.0
overrides: {}
resolved:
  n_envs: 16
  n_timesteps: 2000000
  normalize: true
  env_kwargs:
    random_target: true
    random_start: true
  env_wrapper:
  - - gymnasium.wrappers.RescaleAction
    - min_action: -1.0
      max_action: 1.0
  algo_kwargs:
    policy: MlpPolicy
    n_steps: 512
    batch_size: 2048
    gae_lambda: 0.95
    gamma: 0.995
    n_epochs: 10
    ent_coef: 0.0
    learning_rate: lin_3e-4
    clip_range: 0.2
    policy_kwargs: dict(log_std_init=-3.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))
versions:
  python: 3.11.7
  softrigid: 0.1.0
  numpy: 2.4.6
  gymnasium: 1.4.0
  scipy: 1.17.1
  numba: 0.68.1
  pyyaml: 6.0.5
  stable-baselines3: 2.9.2
  torch: 2.13.0+cpu
  dynamixel-sdk: 4.1.0

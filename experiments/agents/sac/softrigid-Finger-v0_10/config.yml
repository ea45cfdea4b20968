# softrigid train: the resolved configuration of this run
env_id: softrigid/Finger-v0
algo: sac
seed: 4
device: cpu
device_requested: cpu
hyperparams_file: experiments/config/sac.yml
hyperparams:
  n_envs: 8
  n_timesteps: 64000
  policy: MlpPolicy
  normalize: dict(norm_obs=True, norm_reward=False)
  learning_rate: 0.001
  buffer_size: 300000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.98
  train_freq: 1
  gradient_steps: 2
  policy_kwargs: dict(net_arch=[64, 64])
  env_kwargs:
    random_target: true
    random_start: true
  env_wrapper:
  - softrigid.experiments.rl_wrappers.AgentObservation:
      kinds:
      - error
  - gymnasium.wrappers.RescaleAction:
      min_action: -1.0
      max_action: 1.0
  target_entropy: -4.0
overrides: {}
resolved:
  n_envs: 8
  n_timesteps: 128000
  normalize:
    norm_obs: true
    norm_reward: false
  env_kwargs:
    random_target: true
    random_start: true
  env_wrapper:
  - - softrigid.experiments.rl_wrappers.ResidualAction
    - base: pd:none
      scale: 1.0
  - - softrigid.experiments.rl_wrappers.AgentObservation
    - kinds:
      - error
  - - gymnasium.wrappers.RescaleAction
    - min_action: -1.0
      max_action: 1.0
  algo_kwargs:
    policy: MlpPolicy
    learning_rate: 0.001
    buffer_size: 300000
    batch_size: 256
    learning_starts: 1000
    gamma: 0.98
    train_freq: 1
    gradient_steps: 2
    policy_kwargs: dict(net_arch=[64, 64])
    target_entropy: -4.0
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

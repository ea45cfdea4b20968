# softrigid run record (format 1): what made this run
format: 1
command: train
argv:
- softrigid
- train
- softrigid/Finger-v0
- --hyperparams
- experiments/config/ppo-finger-residual.yml
- --residual
- pd:feedforward
- --residual-scale
- '0.1'
- --observation
- error
- integral
- --error-reward
- '2'
- --randomize
- coupling=neo_hookean
- --set
- policy_kwargs=dict(log_std_init=-2.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))
- --timesteps
- '300000'
- --seed
- '0'
- --no-progress
- --out
- experiments/agents/ppo/softrigid-Finger-v0_16
cwd: experiments/agents/ppo
time: '2026-12-18T15:20:15+00:00'
duration_s: 1624.505
env_id: softrigid/Finger-v0
env_kwargs:
  random_target: true
  random_start: true
gains: null
seed: 0
seeds:
- 10000
- 10001
- 10002
- 10003
- 10004
args:
  algo: ppo
  timesteps: 300000
  n_envs: 16
  device: cpu
  residual: pd:feedforward
  residual_scale: 0.1
  observation:
  - error
  - integral
  error_reward: 2.0
  randomize:
    coupling:
    - neo_hookean
  resume: false
  interrupted: false
  signal: null
  trained_timesteps: 303104
  evaluations: 10
  wall_time_s: 1624.504
outputs:
- best_model.zip
- best_vecnormalize.pkl
- config.yml
- evaluations.csv
- model.zip
- monitor.csv
- progress.csv
- training.png
- vecnormalize.pkl
git_commit: 2cccaac59abe6e4a87598073f553de6357e3bfc1
git_dirty: true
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
platform: Linux-6.18.44-fc-v3296-x86_64-with-glibc2.36

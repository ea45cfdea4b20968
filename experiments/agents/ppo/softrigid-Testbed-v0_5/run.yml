# softrigid run record (format 1): what made this run
format: 1
command: train
argv:
- softrigid
- train
- softrigid/Testbed-v0
- --env-kwargs
- effects=testbed
- --residual
- pd:feedback
- --residual-scale
- '0.5'
- --observation
- error
- integral
- --set
- learning_rate=lin_3e-4
- --timesteps
- '400000'
- --seed
- '4'
- --no-progress
- --out
- experiments/agents/ppo/softrigid-Testbed-v0_5
cwd: (a folder outside the repository)
time: '2026-12-18T16:43:25+00:00'
duration_s: 66.01
env_id: softrigid/Testbed-v0
env_kwargs:
  random_target: true
  random_start: true
  effects: testbed
gains: null
seed: 4
seeds:
- 10000
- 10001
- 10002
- 10003
- 10004
args:
  algo: ppo
  timesteps: 400000
  n_envs: 16
  device: cpu
  residual: pd:feedback
  residual_scale: 0.5
  observation:
  - error
  - integral
  error_reward: null
  randomize: {}
  resume: false
  interrupted: false
  signal: null
  trained_timesteps: 401408
  evaluations: 10
  wall_time_s: 66.01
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
git_commit: e1519bb307120ca7f305da9378c925ffae26608c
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

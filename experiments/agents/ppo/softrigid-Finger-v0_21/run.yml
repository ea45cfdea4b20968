# softrigid run record (format 1): what made this run
format: 1
command: train
argv:
- softrigid
- train
- softrigid/Finger-v0
- --algo
- ppo
- --seed
- '4'
- --out
- experiments/agents/ppo/softrigid-Finger-v0_21
- --no-progress
cwd: (a folder outside the repository)
time: '2026-12-18T20:23:50+00:00'
duration_s: 298.098
env_id: softrigid/Finger-v0
env_kwargs:
  random_target: true
  random_start: true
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
  timesteps: 2000000
  n_envs: 16
  device: cpu
  residual: null
  residual_scale: null
  observation: []
  error_reward: null
  randomize: {}
  resume: false
  interrupted: false
  signal: null
  trained_timesteps: 2007040
  evaluations: 10
  wall_time_s: 298.098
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
git_commit: 50ed118db7651d827360e11c707ca75eebb9310a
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

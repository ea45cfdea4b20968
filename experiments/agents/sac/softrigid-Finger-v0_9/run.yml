# softrigid run record (format 1): what made this run
format: 1
command: train
argv:
- softrigid
- train
- softrigid/Finger-v0
- --algo
- sac
- --residual
- pd:none
- --residual-scale
- '1'
- --timesteps
- '128000'
- --seeds
- 0-4
- --out
- experiments/agents/sac
- --no-progress
cwd: (a folder outside the repository)
time: '2026-12-18T19:12:47+00:00'
duration_s: 349.53
env_id: softrigid/Finger-v0
env_kwargs:
  random_target: true
  random_start: true
gains: null
seed: 3
seeds:
- 10000
- 10001
- 10002
- 10003
- 10004
args:
  algo: sac
  timesteps: 128000
  n_envs: 8
  device: cpu
  residual: pd:none
  residual_scale: 1.0
  observation: []
  error_reward: null
  randomize: {}
  resume: false
  interrupted: false
  signal: null
  trained_timesteps: 128000
  evaluations: 10
  wall_time_s: 349.53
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
git_commit: b5490743047d3caa78c0be581b7899b88340d7ae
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

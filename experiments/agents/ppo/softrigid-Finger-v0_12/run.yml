# softrigid run record (format 1): what made this run
# (trained into a temporary folder, then copied to experiments/agents/finger-ppo and exported here)
format: 1
command: train
argv:
- softrigid
- train
- softrigid/Finger-v0
- --algo
- ppo
- --seed
- '0'
- --out
- experiments/agents/finger-ppo
- --no-progress
cwd: .
time: '2026-12-18T08:36:19+00:00'
duration_s: 194.223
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
  timesteps: 2000000
  n_envs: 16
  device: cpu
  residual: null
  randomize: {}
  resume: false
  interrupted: false
  trained_timesteps: 2007040
  wall_time_s: 194.223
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
git_commit: 724325ba7e6c4c2f4143c527b8afe318a08443ad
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
platform: Linux-6.18.44-fc-v2836-x86_64-with-glibc2.36

# How much does an RL agent's result on the finger depend on its seed, at a small fixed budget?
# Algorithm x 5 seeds; each trial trains, then evaluates the final model on 8 random targets.
# Runs locally (10 trials of 1 CPU each); a real budget (timesteps: 1e6, the zoo file's) needs a
# cluster: softrigid sweep experiments/sweeps/rl-seeds.yml --address HOST:PORT
name: rl-seeds
description: algorithm x 5 seeds at 4096 steps on the finger
job:
  train:
    env_id: softrigid/Finger-v0
    timesteps: 4096
    n_envs: 4
    torch_threads: 1             # the trial's CPUs: torch and numba threads
    eval_freq: 1024              # the run's periodic evaluation (training.png), 4 times
    eval_episodes: 8
axes:
  - field: algo
    values: [ppo, a2c]
  - field: seed
    values: [0, 1, 2, 3, 4]
metrics: [steady_state_error, return, trained_steps, train_time_s]

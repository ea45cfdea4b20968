# TQC (sb3-contrib) on the finger from scratch, at the settings found for SAC (sac.yml: observations
# normalized, rewards raw, the error observation, gamma 0.98, entropy target -4; docs/rl.md): how
# many of the top quantiles to drop per critic, TQC's own knob against overestimation. 10 quantiles a critic instead
# of the default 25, so a gradient step costs what SAC's does (measured: 11.5 ms against 10.9-13.3
# ms for SAC 64x64, batch 256, one torch thread, load 14; 25 quantiles: 42 ms). Single seed, 48k
# steps, the final model on 20 random targets (seeds 10000..).
#   softrigid sweep experiments/sweeps/finger-tqc-search.yml --out runs/sweep-finger-tqc
#   softrigid sweep --resume runs/sweep-finger-tqc
name: finger-tqc-search
description: TQC top quantiles dropped per net (1, 2 of 10), 48k steps, seed 0
job:
  train:
    env_id: softrigid/Finger-v0
    algo: tqc
    timesteps: 48000
    n_envs: 8
    seed: 0
    torch_threads: 1
    eval_freq: 8000
    eval_episodes: 20
axes:
  - field: overrides.top_quantiles_to_drop_per_net
    name: drop
    values: [1, 2]
metrics: [steady_state_error, return, trained_steps, train_time_s]
plots: false

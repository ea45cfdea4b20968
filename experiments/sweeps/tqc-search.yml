# TQC (sb3-contrib) on the other envs at the settings SAC's searches found there (tqc.yml, docs/rl.md):
# how many of the top quantiles to drop per critic (1 or 2 of 10), TQC's own knob against
# overestimation, as finger-tqc-search.yml asked it on the finger. Single-seed trials of 48k env
# steps, 8 copies on the native vector env; each trial's final model on 20 random targets (seeds
# 10000.., not the protocol's). What won went into tqc.yml's entries.
#   softrigid sweep experiments/sweeps/tqc-search.yml --out runs/sweep-tqc
#   softrigid sweep --resume runs/sweep-tqc      # after a stop: only the unfinished trials
name: tqc-search
description: TQC top quantiles dropped per net (1, 2 of 10) on Flipper, Testbed and TestbedForce, 48k steps, seed 0
job:
  train:
    env_id: softrigid/Testbed-v0
    algo: tqc
    timesteps: 48000
    n_envs: 8
    seed: 0
    torch_threads: 1
    eval_freq: 8000
    eval_episodes: 20
axes:
  - field: env_id
    name: env
    values: [softrigid/Flipper-v0, softrigid/Testbed-v0, softrigid/TestbedForce-v0]
  - field: overrides.top_quantiles_to_drop_per_net
    name: drop
    values: [1, 2]
metrics: [steady_state_error, force_error_rel, return, trained_steps, train_time_s]
plots: false

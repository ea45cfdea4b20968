# PPO on the sensorless force task (TestbedForce-v0) with what SAC's searches found (docs/rl.md):
# rewards left raw (the error observation needs a joint-angle goal,
# which the force task has not). Single-seed trials of 200k env steps on the native vector env,
# ppo.yml's TestbedForce entry underneath; each trial's final model on 20 random targets (seeds
# 10000..). Variant q0 is the entry as it is. Results: docs/rl.md, "The other envs".
#   softrigid sweep experiments/sweeps/testbedforce-ppo-search.yml --out runs/sweep-testbedforce-ppo
#   softrigid sweep --resume runs/sweep-testbedforce-ppo
name: testbedforce-ppo-search
description: PPO on TestbedForce-v0, the entry vs raw rewards, 200k steps, seed 0
job:
  train:
    env_id: softrigid/TestbedForce-v0
    algo: ppo
    timesteps: 200000
    seed: 0
    torch_threads: 1
    eval_freq: 40000
    eval_episodes: 20
axes:
  - field: overrides
    name: variant
    values:
      - {}                                           # q0: ppo.yml's TestbedForce entry as it is
      -                                              # q1: rewards raw
        normalize: "dict(norm_obs=True, norm_reward=False)"
metrics: [force_error_rel, steady_state_error, return, trained_steps, train_time_s]
plots: false

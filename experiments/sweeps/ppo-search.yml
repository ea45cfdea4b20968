# PPO with what SAC's searches found (docs/rl.md): does observing the tracking error, with rewards
# left raw, make PPO learn the regulation tasks? Single-seed trials of 200k
# env steps on the native vector env (16 copies), each env's own ppo.yml entry underneath; each
# trial's final model on 20 random targets (seeds 10000.., not the protocol's 0..19). Variant p0 is
# the entry as it is (observations and rewards normalized, the raw target). What won went into
# ppo.yml's entries. Results: docs/rl.md, "The other envs".
#   softrigid sweep experiments/sweeps/ppo-search.yml --out runs/sweep-ppo
#   softrigid sweep --resume runs/sweep-ppo      # after a stop: only the unfinished trials
name: ppo-search
description: PPO on Finger, Flipper and Testbed, the entry vs error observation and raw rewards, 200k steps, seed 0
job:
  train:
    env_id: softrigid/Finger-v0
    algo: ppo
    timesteps: 200000
    seed: 0
    torch_threads: 1
    eval_freq: 40000
    eval_episodes: 20
axes:
  - field: env_id
    name: env
    values: [softrigid/Finger-v0, softrigid/Flipper-v0, softrigid/Testbed-v0]
  - field: overrides
    name: variant
    values:
      - {}                                           # p0: the env's ppo.yml entry as it is
      -                                              # p1: observe the error, rewards raw
        normalize: "dict(norm_obs=True, norm_reward=False)"
        env_wrapper:
          - softrigid.experiments.rl_wrappers.AgentObservation: {kinds: [error]}
          - gymnasium.wrappers.RescaleAction: {min_action: -1.0, max_action: 1.0}
metrics: [steady_state_error, return, trained_steps, train_time_s]
plots: false

# Which SAC settings learn the testbed's regulation (Testbed-v0, the ideal plant: the model the
# paper's laws are built from) from scratch on a 2-core CPU? The finger's screening
# (finger-sac-search.yml) repeated at the same small budget: single-seed trials of 48k env steps,
# 8 copies on the native vector env, 2 gradient steps of 64x64 networks per vector step, rewards
# raw and observations normalized (what learned on every finger seed); each trial's final model on
# 20 random targets (seeds 10000.., not the protocol's 0..19). Each variant sets every key it
# varies. The winner went into sac.yml's Testbed entry. Results: docs/rl.md, "The other envs".
#   softrigid sweep experiments/sweeps/testbed-sac-search.yml --out runs/sweep-testbed-sac
#   softrigid sweep --resume runs/sweep-testbed-sac      # after a stop: only the unfinished trials
name: testbed-sac-search
description: SAC on Testbed-v0, raw target vs error observation x (gamma, entropy target), 48k steps, seed 0
job:
  train:
    env_id: softrigid/Testbed-v0
    algo: sac
    timesteps: 48000
    n_envs: 8
    seed: 0
    torch_threads: 1
    eval_freq: 8000
    eval_episodes: 20
axes:
  - field: overrides
    name: variant
    values:
      - &raw                                         # t0: the raw target, the zoo's gamma and entropy target
        normalize: "dict(norm_obs=True, norm_reward=False)"
        policy_kwargs: "dict(net_arch=[64, 64])"
        gradient_steps: 2
        learning_starts: 1000
        gamma: 0.99
        target_entropy: auto
        env_wrapper:
          - gymnasium.wrappers.RescaleAction: {min_action: -1.0, max_action: 1.0}
      - <<: *raw                                     # t1: observe the error (the finger's winner)
        gamma: 0.98
        target_entropy: -4.0
        env_wrapper: &error
          - softrigid.experiments.rl_wrappers.AgentObservation: {kinds: [error]}
          - gymnasium.wrappers.RescaleAction: {min_action: -1.0, max_action: 1.0}
      - <<: *raw                                     # t2: observe the error, the zoo's gamma and entropy target
        env_wrapper: *error
metrics: [steady_state_error, return, trained_steps, train_time_s]
plots: false

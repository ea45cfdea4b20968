# Which SAC settings learn the sensorless force task (TestbedForce-v0: press the wall with a random
# F_d, the force never observed) from scratch on a 2-core CPU? The finger's screening
# (finger-sac-search.yml) at the same small budget: single-seed trials of 48k env steps, 8 copies
# on the native vector env, 2 gradient steps of 64x64 networks per vector step, rewards raw and
# observations normalized; each trial's final model on 20 random targets (seeds 10000..). The error
# observation needs a joint-angle goal, which the force task has not, so the variants are the
# horizon, the entropy target and the learning rate. The winner went into sac.yml's TestbedForce
# entry. Results: docs/rl.md, "The other envs".
#   softrigid sweep experiments/sweeps/testbedforce-sac-search.yml --out runs/sweep-testbedforce-sac
#   softrigid sweep --resume runs/sweep-testbedforce-sac
name: testbedforce-sac-search
description: SAC on TestbedForce-v0, (gamma, entropy target) x learning rate, 48k steps, seed 0
job:
  train:
    env_id: softrigid/TestbedForce-v0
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
      - &raw                                         # f0: the zoo's gamma and entropy target
        normalize: "dict(norm_obs=True, norm_reward=False)"
        policy_kwargs: "dict(net_arch=[64, 64])"
        gradient_steps: 2
        learning_starts: 1000
        learning_rate: 0.001
        gamma: 0.99
        target_entropy: auto
        env_wrapper:
          - gymnasium.wrappers.RescaleAction: {min_action: -1.0, max_action: 1.0}
      - <<: *raw                                     # f1: the finger's horizon and entropy target
        gamma: 0.98
        target_entropy: -4.0
      - <<: *raw                                     # f2: a smaller learning rate
        learning_rate: 0.0003
metrics: [force_error_rel, steady_state_error, return, trained_steps, train_time_s]
plots: false

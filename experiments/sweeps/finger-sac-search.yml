# Which SAC settings learn the finger's regulation from scratch fastest on a 2-core CPU? A screening
# of single-seed trials at a small fixed budget (48k env steps, 8 copies on the native vector env,
# 2 gradient steps of 64x64 networks per vector step: an update-to-data ratio of 1/4, chosen from
# the measured step costs in docs/rl.md); each trial's final model is evaluated on 20 random targets
# (seeds 10000.., not the protocol's 0..19, so the choice is not made on the reported episodes).
# Each variant sets every key it varies, so the trials do not depend on what sac.yml's Finger entry
# holds now (the winner, s2, went there and was trained with --seeds 0-4). Results: docs/rl.md.
#   softrigid sweep experiments/sweeps/finger-sac-search.yml --out runs/sweep-finger-sac
#   softrigid sweep --resume runs/sweep-finger-sac      # after a stop: only the unfinished trials
name: finger-sac-search
description: SAC observation x gamma x entropy target x gSDE x L1 reward, 48k steps, seed 0
job:
  train:
    env_id: softrigid/Finger-v0
    algo: sac
    timesteps: 48000
    n_envs: 8
    seed: 0
    torch_threads: 1
    eval_freq: 8000
    eval_episodes: 20
axes:
  # one configuration a value: each a complete set of --set overrides on sac.yml's Finger entry
  - field: overrides
    name: variant
    values:
      - gradient_steps: 2                            # s0: the raw target, the zoo's defaults
        learning_starts: 1000
        gamma: 0.99
        target_entropy: auto
        env_wrapper:
          - gymnasium.wrappers.RescaleAction: {min_action: -1.0, max_action: 1.0}
      - gradient_steps: 2                            # s1: observe the error, shorter horizon
        learning_starts: 1000
        gamma: 0.98
        target_entropy: auto
        env_wrapper: &error
          - softrigid.experiments.rl_wrappers.AgentObservation: {kinds: [error]}
          - gymnasium.wrappers.RescaleAction: {min_action: -1.0, max_action: 1.0}
      - gradient_steps: 2                            # s2: and a lower entropy target than -dim(A)
        learning_starts: 1000
        gamma: 0.98
        target_entropy: -4.0
        env_wrapper: *error
      - gradient_steps: 2                            # s3: and the integral of the error
        learning_starts: 1000
        gamma: 0.98
        target_entropy: -4.0
        env_wrapper:
          - softrigid.experiments.rl_wrappers.AgentObservation: {kinds: [error, integral]}
          - gymnasium.wrappers.RescaleAction: {min_action: -1.0, max_action: 1.0}
      - gradient_steps: 2                            # s4: state-dependent exploration (gSDE)
        learning_starts: 1000
        gamma: 0.98
        target_entropy: -4.0
        use_sde: true
        env_wrapper: *error
      - gradient_steps: 2                            # s5: the L1 error term in the training reward
        learning_starts: 1000
        gamma: 0.98
        target_entropy: -4.0
        env_wrapper:
          - softrigid.experiments.rl_wrappers.ErrorReward: {weight: 0.2}
          - softrigid.experiments.rl_wrappers.AgentObservation: {kinds: [error]}
          - gymnasium.wrappers.RescaleAction: {min_action: -1.0, max_action: 1.0}
metrics: [steady_state_error, return, trained_steps, train_time_s]
plots: false

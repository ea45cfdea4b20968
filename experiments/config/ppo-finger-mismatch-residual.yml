# Residual PPO on the paper's compensated law under coupling-law mismatch (rl-baselines3-zoo's
# format): Finger-v0's plant is neo-Hookean, the law `pd:feedforward` keeps its linear model, and the
# agent's torque (+-0.1 N m) is added to it, as the leaderboard's "mismatch" condition sets it up:
#   softrigid train softrigid/Finger-v0 --hyperparams THIS_FILE --seed 0
# (the command line has no option for the base's own model; this file gives it).
# Results: docs/rl-where-it-pays.md.
#
# How the mismatch is made: the plant is built neo-Hookean (env_kwargs coupling), and the residual's
# base keeps a linear model of its own (ResidualAction's `controller: {coupling: linear}`, what
# the leaderboard's mismatch condition gives its controllers), so it trains on the native vector
# env and its periodic evaluations run on the mismatched plant too. (The first seed, agent _16,
# was trained before the base had a model option: a DomainRandomization wrapper rebuilt the plant
# neo-Hookean at every reset on single envs, 27 min at load 15; the same law and plant.)
#
# How it was chosen (one seed): on 20 random targets with the plant neo-Hookean, pd:feedforward with
# its exact model and with the linear one hold their set points with torques 0.017/0.013 N m apart
# per joint on average, 0.047/0.056 at most (mean of the last 2 s); +-0.1 N m covers that with a
# small noise (std e^-2 of the range, 0.014 N m). The error the linear model leaves (0.011 rad) makes
# a squared-error reward of ~1e-4 a step, so an L1 error term (weight 2) pulls harder; without it
# (150k steps) the agent matched pd:feedforward (0.0115 rad against 0.0109).
softrigid/Finger-v0:
  n_envs: 16
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  normalize: true
  n_steps: 256
  batch_size: 1024
  gae_lambda: 0.95
  gamma: 0.99
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: lin_3e-4
  clip_range: 0.2
  policy_kwargs: "dict(log_std_init=-2.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  env_kwargs:
    random_target: true
    random_start: true
    coupling: neo_hookean
  env_wrapper:
    - softrigid.experiments.rl_wrappers.ResidualAction:
        base: "pd:feedforward"
        controller: {coupling: linear}
        scale: 0.1
    - softrigid.experiments.rl_wrappers.ErrorReward:
        weight: 2.0
    - softrigid.experiments.rl_wrappers.AgentObservation:
        kinds: [error, integral]
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0

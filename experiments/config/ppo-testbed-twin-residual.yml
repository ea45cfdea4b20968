# Residual PPO on the testbed twin with its unmodeled effects (rl-baselines3-zoo's format): the
# agent's torque (+-0.5 N m) is added to the paper's compensated law `pd:feedback`, on
# `softrigid/Testbed-v0` with `effects="testbed"` (docs/models.md, "The testbed twin's effects"):
#   python -m rl_zoo3.train --algo ppo --env softrigid/Testbed-v0 --gym-packages softrigid.envs -conf THIS_FILE
#   softrigid train softrigid/Testbed-v0 --hyperparams THIS_FILE --seeds 0-4
# (the same as `softrigid train softrigid/Testbed-v0 --env-kwargs effects=testbed --residual
# pd:feedback --residual-scale 0.5 --observation error integral --set learning_rate=lin_3e-4
# --timesteps 400000`, the command of the committed agents). Results: docs/rl-where-it-pays.md.
#
# How it was chosen (one seed screened, then 5 seeds):
# - the scale: on 20 random targets pd:feedback commands 0.22 N m at steady state (mean |tau| of
#   each episode's last second, at most 0.29) but the motor delivers 0.02 N m of it: the XM430
#   curve spends about 0.23 N m of current before any torque (its dead zone), while the ideal
#   plant holds the same targets with 0.04 N m (at most 0.08). What the law misses is therefore
#   about 0.23-0.31 N m; +-0.5 N m covers it with margin and keeps the exploration noise small
#   (std e^-2 of the range: 0.07 N m). A scale below 0.25 N m could not close the gap.
# - the observation: the error and its integral (the classical answer to a steady-state error).
# - the rest is ppo.yml's default entry with lin_3e-4: lin_1e-4 (ppo.yml's) was still improving at
#   150k steps (training evaluation -33 against pd:feedback's -67 on the same 5 episodes);
#   lin_3e-4 reached -12 at 400k and flattened (-12.0 at 360k, -12.1 at 400k).
softrigid/Testbed-v0:
  n_envs: 16
  n_timesteps: !!float 4e5
  policy: MlpPolicy
  normalize: true
  n_steps: 256
  batch_size: 1024
  gae_lambda: 0.95
  gamma: 0.99
  n_epochs: 5
  ent_coef: 0.0
  learning_rate: lin_3e-4
  clip_range: 0.1
  policy_kwargs: "dict(log_std_init=-2.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  env_kwargs:
    random_target: true
    random_start: true
    effects: testbed
  env_wrapper:
    - softrigid.experiments.rl_wrappers.ResidualAction:
        base: "pd:feedback"
        scale: 0.5
    - softrigid.experiments.rl_wrappers.AgentObservation:
        kinds: [error, integral]
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0

algo: ppo
env: softrigid/Finger-v0
env_kwargs:
  random_start: true
  random_target: true
seed: 4

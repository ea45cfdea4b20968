algo: ppo
env: softrigid/Finger-v0
env_kwargs:
  coupling: neo_hookean
  random_start: true
  random_target: true
seed: 3

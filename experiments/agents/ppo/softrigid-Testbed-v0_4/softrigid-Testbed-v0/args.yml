algo: ppo
env: softrigid/Testbed-v0
env_kwargs:
  effects: testbed
  random_start: true
  random_target: true
seed: 2

# @package _global_
# The cart-pole of Barto, Sutton & Anderson (1983) balanced model-free by PPO, 16 robots per seed.
# Why each value: docs/guides/presets.md#cartpole
defaults:
  - override /robot: cartpole
  - override /learner: ppo

sim_time: 240.0
num_envs: 16
starts:
  mode: uniform
learner:
  gamma: 0.98
  minibatch_size: 256
  lr: 0.001
  anneal_lr: true             # linear decay to 0 over the run (0.5 lr when learning stops)
  explore_until: 0.5          # learn for 120 s, then deploy the mean action for 120 s

# @package _global_
# The paper's pendulum with PPO from TorchRL's parts, 16 robots per seed.
# Why each value: docs/guides/presets.md#pendulum_ppo
defaults:
  - override /robot: pendulum
  - override /learner: ppo

num_envs: 16
starts:
  mode: uniform
learner:
  gamma: 0.98
  minibatch_size: 256
  lr: 0.001

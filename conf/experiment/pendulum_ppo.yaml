# @package _global_
# The paper's pendulum task (reward, failure |x| >= 0.3, u_max = 5, dt = 0.01 s) with PPO from
# TorchRL's parts (learners/ppo.py): 16 robots per seed starting uniformly over the start box.
defaults:
  - override /robot: pendulum
  - override /learner: ppo

sim_time: 120.0
num_envs: 16
starts:
  mode: uniform
env:
  dt: 0.01
learner:
  gamma: 0.98
  rollout_steps: 64
  minibatch_size: 256
  epochs: 4
  lr: 0.001

# @package _global_
# A Talos leg hanging from its fixed pelvis reaches and holds q* (robot leg_swing) with PPO from
# TorchRL's parts (learners/ppo.py): 16 robots per seed from the task's start (hanging), actions
# around the gravity torques holding q*.
defaults:
  - override /robot: leg_swing
  - override /learner: ppo

sim_time: 120.0
num_envs: 16
env:
  dt: 0.01
learner:
  action_offset: equilibrium  # u = tau* + a, tau* = RNEA(q*, 0, 0)
  u_max: [30.0, 30.0, 30.0]   # N*m per joint around tau*
  gamma: 0.98
  rollout_steps: 64
  minibatch_size: 256
  epochs: 4
  lr: 0.001
  init_std: 0.3

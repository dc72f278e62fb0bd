# @package _global_
# A Talos leg hanging from its pelvis reaches and holds q* (PPO).
# Why each value: docs/guides/presets.md#leg_swing_ppo
defaults:
  - override /robot: leg_swing
  - override /learner: ppo

num_envs: 16
learner:
  action_offset: equilibrium  # u = tau* + a, tau* = RNEA(q*, 0, 0)
  u_max: [30.0, 30.0, 30.0]   # N*m per joint around tau*
  gamma: 0.98
  minibatch_size: 256
  lr: 0.001
  init_std: 0.3

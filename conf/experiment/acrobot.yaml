# @package _global_
# Spong's acrobot held upright by its elbow: PPO as a residual on the LQR (uses the model).
# Why each value: docs/guides/presets.md#acrobot
defaults:
  - override /robot: acrobot
  - override /learner: ppo

num_envs: 16
starts:
  mode: uniform
learner:
  action_offset: lqr          # u = u_LQR(x) + a, a ~ TanhNormal over +-u_max
  u_max: [2.0]                # N*m of learned correction on the elbow (the LQR has 20)
  gamma: 0.98
  minibatch_size: 256
  lr: 0.001
  init_std: 0.3

# @package _global_
# The 3-D stance (a six-joint Talos leg on a free-flyer foot with four sole corners in
# friction cones) balanced by PPO as a residual on the welded leg's LQR softened on the
# contact (model inside): u = u_eq + clip(-diag(g) K dx, +-c) + a, from uniform starts over
# the evaluation box; learn 120 s, then deploy the mean action 120 s. g and c:
# `pinrl-soften robot=leg_stand_3d learner=lqr --seed 777` (not the evaluation's starts).
# Tuned on seeds 100-103; measured: docs/guides/contact.md
defaults:
  - override /robot: leg_stand_3d
  - override /learner: ppo

num_envs: 16
sim_time: 240.0
starts:
  mode: uniform               # over the box (±0.03 rad, ±0.2 rad/s on each joint): its test starts
learner:
  action_offset: lqr          # with a = 0 the policy is the softened LQR
  prior_gain_scale: [0.938, 1.6, 1.59, 1.12, 2.51, 0.299]      # g (joint order as u_max)
  prior_clip: [49.17, 108.3, 463.7, 264.9, 126.4, 101.8]       # c, N*m; plain LQR until 2026-12-25
  u_max: [30.0, 30.0, 60.0, 30.0, 30.0, 30.0]  # N*m: ankle roll, ankle pitch, knee, hip pitch, roll, yaw
  init_std: 0.1
  explore_until: 0.5

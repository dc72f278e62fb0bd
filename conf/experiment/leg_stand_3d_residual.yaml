# @package _global_
# The 3-D stance (a six-joint Talos leg on a free-flyer foot with four sole corners in
# friction cones) balanced by PPO as a residual on the welded leg's LQR (model inside):
# u = u_LQR(x) + a, from uniform starts over the evaluation box; learn 120 s, then deploy the
# mean action 120 s. Tuned on seeds 100-103; measured: docs/guides/contact.md
defaults:
  - override /robot: leg_stand_3d
  - override /learner: ppo

num_envs: 16
sim_time: 240.0
starts:
  mode: uniform               # over the box (±0.03 rad, ±0.2 rad/s on each joint): its test starts
learner:
  action_offset: lqr          # u = u_LQR(x) + a: with a = 0 the policy is the LQR
  u_max: [30.0, 30.0, 60.0, 30.0, 30.0, 30.0]  # N*m: ankle roll, ankle pitch, knee, hip pitch, roll, yaw
  init_std: 0.1
  explore_until: 0.5

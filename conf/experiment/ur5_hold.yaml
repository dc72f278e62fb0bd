# @package _global_
# A UR5 arm from example-robot-data, described only in YAML (robot=urdf), holds its posture
# against gravity, model-free (PPO), from starts over the evaluation box. Why each value:
# docs/guides/your_robot.md
defaults:
  - override /robot: urdf
  - override /learner: ppo

robot:
  erd: ur5
  task: hold
num_envs: 16
sim_time: 120.0
starts:
  mode: uniform               # over the box (±0.1 rad, ±0.5 rad/s): the starts it is tested on
learner:
  action_offset: equilibrium  # u = tau* + a, tau* = RNEA(q*, 0, 0)
  u_max: [40.0, 40.0, 40.0, 5.0, 5.0, 5.0]  # N*m per joint around tau* (shoulder, elbow; wrists)
  gamma: 0.98
  minibatch_size: 256
  lr: 0.001
  init_std: 0.3

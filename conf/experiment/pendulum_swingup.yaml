# @package _global_
# The paper's pendulum (u_max = 5 N·m < m g l) swung up from anywhere on the circle by SAC.
# Why each value: docs/guides/presets.md#pendulum_swingup
defaults:
  - override /robot: pendulum
  - override /learner: sac

robot:
  task: swingup
sim_time: 300.0
env:
  dt: 0.05
starts:
  mode: uniform
eval:
  seconds: 20.0

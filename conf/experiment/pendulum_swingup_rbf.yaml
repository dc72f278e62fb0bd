# @package _global_
# The paper's learner (RBF actor-critic) swinging its pendulum up from anywhere on the circle.
# Why each value: docs/guides/presets.md#pendulum_swingup_rbf
defaults:
  - override /robot: pendulum
  - override /learner: rbf_actor_critic

robot:
  task: swingup
  swingup:
    rate_cost: 0.02
sim_time: 2000.0
env:
  dt: 0.02
starts:
  mode: uniform
eval:
  seconds: 20.0
learner:
  gamma: 0.985
  critic_lr: 0.3
  critic_lr_normalized: true
  actor_lr: 0.5
  sigma0: 0.5
  noise_time_constant: 0.1
  rbf:
    num_centres: [7, 7, 15]
    low: [-1.0, -1.0, -8.0]
    high: [1.0, 1.0, 8.0]

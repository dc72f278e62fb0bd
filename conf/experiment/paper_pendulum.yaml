# @package _global_
# The seed paper's experiment (sec. III), exactly its parameters.
defaults:
  - override /robot: pendulum
  - override /learner: rbf_actor_critic

sim_time: 120.0
env:
  dt: 0.01
learner:
  gamma: 0.8
  critic_lr: 0.6
  actor_lr: 0.9
  u_max: 5.0
  sigma0: 0.53
  rbf:
    num_centres: [10, 10]

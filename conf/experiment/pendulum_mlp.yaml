# @package _global_
# The paper's pendulum with the MLP actor-critic, 4 robots per seed.
# Why each value: docs/guides/presets.md#pendulum_mlp
defaults:
  - override /robot: pendulum
  - override /learner: mlp_actor_critic

num_envs: 4
starts:
  mode: uniform               # over robot.start_box(): |x| <= 0.25, |x_dot| <= 1
learner:
  u_max: 5.0
  obs_scale: [0.3, 1.0]       # x / failure angle, x_dot in rad/s
  gamma: 0.98                 # horizon 0.5 s instead of 0.05 s (V_max = 50)
  critic_lr: 0.1              # normalized: each step removes about a tenth of delta
  critic_lr_normalized: true  # eta / ||d delta/dw||^2 instead of eta
  actor_trace: 0.9            # actor eligibility trace, decay gamma*lambda_A = 0.882 per step
  sigma0: 2.0                 # sigma = 2 u_max at V = 0 (the torque is clipped to +-u_max)

# @package _global_
# The paper's learner trained to balance from the whole start box.
# Why each value: docs/guides/presets.md#pendulum_balance
defaults:
  - override /robot: pendulum
  - override /learner: rbf_actor_critic

sim_time: 300.0
starts:
  mode: uniform               # over robot.start_box(): |x| <= 0.25, |x_dot| <= 1
pushes:
  rate: 1.0                   # one push per second on average (Poisson)
  size: [2.5]                 # impulse ~ U(-2.5, 2.5) N*m*s: x_dot jumps by up to 2.5 rad/s
eval:
  kicks: [1.0]
learner:
  rbf:
    low: [-0.3, -2.0]
    high: [0.3, 2.0]
  gamma: 0.98                 # horizon 0.5 s (V_max = 50)
  critic_lr: 0.5              # normalized: each step removes half of delta
  critic_lr_normalized: true
  actor_lr: 0.5
  actor_trace: 0.9
  sigma0: 16.0                # sigma = 16 * clip((V_max - V)/V_max, 0.08, 1) N*m; u is clipped to +-5

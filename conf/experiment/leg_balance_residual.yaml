# @package _global_
# Balance the Talos leg with a residual MLP actor-critic on the LQR (uses the model).
# Why each value: docs/guides/presets.md#leg_balance_residual
defaults:
  - override /robot: leg_balance
  - override /learner: mlp_actor_critic

learner:
  action_offset: lqr          # u = u_LQR(x) + u_max tanh(A(x)) + sigma n
  obs_center: equilibrium     # nets see x - x_eq
  u_max: [10.0, 20.0, 10.0]   # ankle, knee, hip (N*m): the learned correction's range
  obs_scale: [0.03, 0.03, 0.03, 0.2, 0.2, 0.2]  # rad, rad/s: the start box
  gamma: 0.95
  critic_lr: 0.5
  critic_lr_normalized: true
  actor_lr: 0.0001
  actor_trace: 0.9
  sigma0: 0.05                # sigma = 0.05 u_max = 0.5/1/0.5 N*m at V = 0

# @package _global_
# Balance the Talos leg with the MLP actor-critic (not solved: 0/20).
# Why each value: docs/guides/presets.md#leg_balance_mlp
defaults:
  - override /robot: leg_balance
  - override /learner: mlp_actor_critic

learner:
  obs_center: equilibrium     # nets see x - x_eq
  action_offset: equilibrium  # u = tau_eq + u_max tanh(A(x)) + sigma n, tau_eq = holding torques
  u_max: [50.0, 100.0, 50.0]  # ankle, knee, hip (N*m around tau_eq); ankle < ~79 N*m ZMP limit
  obs_scale: [0.1, 0.1, 0.1, 1.0, 1.0, 1.0]  # rad, rad/s
  gamma: 0.95                 # horizon 0.2 s (open-loop time constants 0.12-0.33 s), V_max = 20
  critic_lr: 0.5              # normalized: each step removes about half of delta
  critic_lr_normalized: true
  actor_lr: 0.0003
  actor_trace: 0.9            # decay gamma*lambda_A = 0.855 per step
  sigma0: 0.3                 # sigma = 0.3 u_max = 15/30/15 N*m at V = 0

# @package _global_
# A Talos leg hanging from its pelvis reaches and holds q* (MLP actor-critic).
# Why each value: docs/guides/presets.md#leg_swing
defaults:
  - override /robot: leg_swing
  - override /learner: mlp_actor_critic

sim_time: 180.0
learner:
  obs_center: equilibrium     # nets see x - x_eq (x_eq = q* at rest)
  action_offset: equilibrium  # u = tau_eq + u_max tanh(A) + sigma n, tau_eq = gravity torque at q*
  u_max: 30.0                 # N*m per joint around tau_eq
  gamma: 0.98                 # horizon 0.5 s (V_max = 50)
  critic_lr: 0.5              # normalized: each step removes about half of delta
  critic_lr_normalized: true  # eta / ||d delta/dw||^2 instead of eta
  actor_trace: 0.9            # actor eligibility trace, decay gamma*lambda_A = 0.882 per step
  sigma0: 0.4                 # sigma = 0.4 * 30 = 12 N*m at V = 0
  sigma_floor: 0.04           # sigma >= 0.48 N*m once V is near V_max

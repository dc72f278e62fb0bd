# @package _global_
# The paper's learner with its switches beyond the paper (traces, NLMS, OU noise).
# Why each value: docs/guides/presets.md#pendulum_robust
defaults:
  - override /robot: pendulum
  - override /learner: rbf_actor_critic

learner:
  gamma: 0.98                 # horizon 0.5 s instead of 0.05 s (V_max = 50)
  critic_lr: 0.5              # normalized: each step removes half of delta (stable below 2)
  critic_lr_normalized: true  # eta / ||phi - gamma phi'||^2 instead of eta
  actor_lr: 0.1
  actor_trace: 0.9            # actor eligibility trace, decay gamma*lambda_A = 0.882 per step
  sigma0: 2.5                 # sigma = sigma0 * min(1, max(0.08, (V_max - V)/V_max))

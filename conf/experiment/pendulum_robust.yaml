# @package _global_
# The paper's pendulum experiment (same robot, reward, failure |x| >= 0.3, u_max = 5, 120 s, dt = 0.01 s)
# with learner switches beyond the paper (learners/rbf_actor_critic.py). Only learner fields differ from
# paper_pendulum.yaml. Measured 2026-12-13, 100 seeds each: seeds 0-99 success 1.00, median failures 5;
# seeds 1000-1099 success 1.00, median failures 5; final V within 2.6 % of V_max = 50 on every seed.
defaults:
  - override /robot: pendulum
  - override /learner: rbf_actor_critic

sim_time: 120.0
env:
  dt: 0.01
learner:
  u_max: 5.0
  rbf:
    num_centres: [10, 10]
  gamma: 0.98                 # horizon 0.5 s instead of 0.05 s (V_max = 50)
  critic_lr: 0.5              # normalized: each step removes half of delta (stable below 2)
  critic_lr_normalized: true  # eta / ||phi - gamma phi'||^2 instead of eta
  actor_lr: 0.1
  actor_trace: 0.9            # actor eligibility trace, decay gamma*lambda_A = 0.882 per step
  sigma0: 2.5                 # sigma = sigma0 * min(1, max(0.08, (V_max - V)/V_max))

# @package _global_
# The paper's pendulum task (robot, reward, failure |x| >= 0.3, u_max = 5, 120 s, dt = 0.01 s, as
# paper_pendulum.yaml) with the MLP actor-critic (learners/mlp_actor_critic.py), the learner
# switches of pendulum_robust (gamma 0.98, normalized critic step, actor trace) and, as
# pendulum_balance, starts and re-initial states uniform over the pendulum's start box with more
# exploration (sigma0 = 1.0: sigma = u_max = 5 N*m at V = 0).
# Tuned on seeds 0-9 (10 seeds at once, 120 s):
#   before (fixed starts, sigma0 0.5): success 0.3 (num_envs=4: 0.3); uniform starts: 0.4;
#   uniform + sigma0 3.2: 0.6; uniform + sigma0 1.0: 0.7 (300 s: 0.7, actor_lr 0.003: 0.7);
#   + pushes 1/s x 2.5 N*m*s: 0.0; grad_clip 1.0: 0.0. Still bimodal: a seed either balances
#   (basin_vs_lqr 0.8-1.0) or keeps a weak or biased actor that fails every ~0.4 s.
# Measured on unseen seeds in docs/results/learners/.
defaults:
  - override /robot: pendulum
  - override /learner: mlp_actor_critic

sim_time: 120.0
starts:
  mode: uniform               # over robot.start_box(): |x| <= 0.25, |x_dot| <= 1
env:
  dt: 0.01
learner:
  u_max: 5.0
  obs_scale: [0.3, 1.0]       # x / failure angle, x_dot in rad/s
  hidden: [64, 64]
  gamma: 0.98                 # horizon 0.5 s instead of 0.05 s (V_max = 50)
  critic_lr: 0.5              # normalized: each step removes about half of delta
  critic_lr_normalized: true  # eta / ||d delta/dw||^2 instead of eta
  actor_lr: 0.001
  actor_trace: 0.9            # actor eligibility trace, decay gamma*lambda_A = 0.882 per step
  sigma0: 1.0                 # sigma = 1.0 * u_max = 5 N*m at V = 0
  failure_value: zero         # terminal V(x') = 0: "next" (tried) loses the failure signal

# @package _global_
# The paper's pendulum task (robot, reward, failure |x| >= 0.3, u_max = 5, 120 s, dt = 0.01 s, as
# paper_pendulum.yaml) with the MLP actor-critic (learners/mlp_actor_critic.py): 4 robots per seed
# (the member moves by the mean of its 4 robots' eq. 9 / eq. 10 steps), starts and re-initial
# states uniform over the pendulum's start box (as pendulum_balance), gamma 0.98, normalized critic
# step 0.1, actor trace 0.9, sigma0 2.0 (sigma = 2 u_max at V = 0, clipped to +-u_max).
# Why 4 robots: with one, a seed either balances or its actor's output bias random-walks (it moves
# by eta_A delta n each step whatever the state, and delta stays large while it fails), and the mean
# torque swings by +-4 N*m over tens of seconds; the mean of 4 robots' steps has a quarter of the
# variance. Tuned on seeds 0-49 (10 or 20 at once, 120 s; success = no failure in the last 60 s):
#   fixed starts, sigma0 0.5, critic 0.5 (before): 0.3; num_envs=4: 0.3; uniform starts: 0.4;
#   uniform + sigma0 3.2: 0.6, 1.0: 0.7 (300 s: 0.7, actor_lr 0.003: 0.7, grad_clip 1: 0.0,
#   pushes 1/s x 2.5: 0.0); critic 0.2: 0.8; critic 0.2 + sigma0 2.0: 0.9 (seeds 0-9) but 0.5
#   (seeds 10-29); critic 0.1 + sigma0 2.0: 0.7 (actor_lr 5e-4: 0.5, actor_hidden [16]: 0.75,
#   grad_clip 5: 0.0, 240 s: 0.7); + num_envs=4: 1.00 (seeds 10-29), actor_lr 0.003: 0.90.
# Measured on unseen seeds: docs/results/learners/ (the README's table).
defaults:
  - override /robot: pendulum
  - override /learner: mlp_actor_critic

sim_time: 120.0
num_envs: 4
starts:
  mode: uniform               # over robot.start_box(): |x| <= 0.25, |x_dot| <= 1
env:
  dt: 0.01
learner:
  u_max: 5.0
  obs_scale: [0.3, 1.0]       # x / failure angle, x_dot in rad/s
  hidden: [64, 64]
  gamma: 0.98                 # horizon 0.5 s instead of 0.05 s (V_max = 50)
  critic_lr: 0.1              # normalized: each step removes about a tenth of delta
  critic_lr_normalized: true  # eta / ||d delta/dw||^2 instead of eta
  actor_lr: 0.001
  actor_trace: 0.9            # actor eligibility trace, decay gamma*lambda_A = 0.882 per step
  sigma0: 2.0                 # sigma = 2 u_max at V = 0 (the torque is clipped to +-u_max)
  failure_value: zero         # terminal V(x') = 0: "next" (tried) loses the failure signal

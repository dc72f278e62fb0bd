# @package _global_
# A Talos leg hanging from its fixed pelvis (robots/leg_swing.py, robot defaults: target q* = [-0.4, 0.8, -0.4],
# start hanging, reward widths 0.5 rad / 2 rad/s, failure at URDF position/velocity limits) learns to reach and
# hold q* with the MLP actor-critic (learners/mlp_actor_critic.py). Only learner fields, sim_time and env differ
# from the defaults. Task: task_met = max_j |q_j - q*_j| averaged over the last 5 s (noise included) <= 5 deg.
# sim_time is 180 s, longer than the paper's 120 s: with these settings 120 s gives task_met 0.90 on seeds 0-19
# (median error 3.1 deg), too close to the 90 % target; the error keeps shrinking with time (bias of the learned
# posture, mostly the knee, drifts out slowly).
# Measured 2026-12-13 on this 2-core machine (another training run at the same time), with
#   .venv/bin/python -c "from framework.config import compose_train_config as c; from framework.trainer import train;
#   from framework.outputs import summarize; r=train(c(['experiment=leg_swing','num_seeds=20','log.progress=false',
#   'log.figures=false','log.members=0','checkpoint_every=0'])); s=summarize(r,{}); print(s['task_met_rate'],
#   s['final_task_error_median'], s['failures_median'], s['success_rate'], s['wall_time'])"
# seeds 0-19: task_met 0.95 (19/20), median final task error 2.55 deg (q90 ~4.8), median failures 7, success 1.00,
#   wall 88-129 s (load-dependent); seeds 100-119 (seed=100, checked once, not tuned on): task_met 0.95 (19/20),
#   median error 3.25 deg, median failures 10, success 1.00, wall 88 s. Margin is thin: on each range a few seeds
#   sit at 4.4-4.9 deg and the miss is at 5.9/6.9 deg; the tuning results were sensitive to every knob (see below).
defaults:
  - override /robot: leg_swing
  - override /learner: mlp_actor_critic

sim_time: 180.0
env:
  dt: 0.01
learner:
  obs_center: equilibrium     # nets see x - x_eq (x_eq = q* at rest): A = 0 is "no correction" at the target
  action_offset: equilibrium  # u = tau_eq + u_max tanh(A) + sigma n, tau_eq = gravity torque holding q*;
                              # the feedback (damping, stiffness) is still learned: A = 0 swings undamped
  u_max: 30.0                 # N*m per joint around tau_eq (10 and 50 tried: worse); the URDF's 160/300/160 is far too coarse
  gamma: 0.98                 # horizon 0.5 s (V_max = 50); 0.95 and 0.99 tried: worse
  critic_lr: 0.5              # normalized: each step removes about half of delta (1.0 tried: worse)
  critic_lr_normalized: true  # eta / ||d delta/dw||^2 instead of eta
  actor_lr: 0.001             # the default (0.003 tried: no better)
  actor_trace: 0.9            # actor eligibility trace, decay gamma*lambda_A = 0.882 per step (0.5, 0.95 worse)
  sigma0: 0.4                 # sigma = 0.4 * 30 = 12 N*m at V = 0: more exploration learns the posture (0.2: 0.70)
  sigma_floor: 0.04           # sigma >= 0.48 N*m once V is near V_max: less noise in the held posture (0.08: 0.85)

# @package _global_
# Balance the re-rooted Talos leg (robot leg_balance, task fields at their defaults) with the MLP
# actor-critic (learners/mlp_actor_critic.py). NOT SOLVED: the issue's target (>= 80 % of 20 seeds with
# no failure in the last 60 s) is not reached; no setting tried learns a stabilising feedback (the
# failure rate does not fall over 120 s, the learnt policy gains at upright look random).
# Choices (learner fields only; dt 0.01 s, sim_time 120 s):
#   obs_center/action_offset = equilibrium: nets see x - x_eq, u = tau_eq + u_max tanh(A) + sigma n.
#   u_max [50, 100, 50]: ankle below the ZMP bound (10 N*m of ankle torque moves the ZMP 12.7 mm, so
#     |tau_ankle| > ~79 N*m leaves the 0.1 m toe in one step); with [90, 150, 90] a seed whose actor
#     saturated failed on ~70 % of steps. LQR (Q = I, R = 1) through this tanh with these u_max and white noise of
#     sigma = 0.2 u_max still balances, so the bound does not rule out a solution.
#   obs_scale: 0.1 rad, 1 rad/s (the visited region: re-init 0.011 rad, |CoM x| 0.1 m ~ 0.13 rad).
#   gamma 0.95, normalized critic step 0.5, actor trace 0.9, actor_lr 3e-4, sigma0 0.3: pendulum_robust's
#     switches; gamma 0.95 failed least of those tried (about the zero actor's rate, ~0.8 s per episode).
# Measured 2026-12-14 on this 2-core machine (another training run at once), with
#   .venv/bin/python -c "from framework.config import compose_train_config as c; from framework.trainer import train;
#   from framework.outputs import summarize; r=train(c(['experiment=leg_balance_mlp','num_seeds=20','log.progress=false',
#   'log.figures=false','log.members=0','checkpoint_every=0'])); s=summarize(r,{});
#   print(s['success_rate'], s['failures_median'], s['wall_time'])"
# seeds 0-19: success 0/20, median failures 157, wall 110 s; seeds 100-119 (seed=100): success 0/20,
# median 170, wall 109 s (the two ranges run at once). The zero actor alone fails every ~0.8 s (~150 per
# 120 s): what is learnt is no better. Also tried (6-8 seeds, 30-120 s, none learnt): gamma 0.98, sigma0
# 0.15/0.5/1.0, actor_lr 3e-5..1e-3, OU noise tau 0.05/0.1 s, obs_scale 0.03 rad/0.3 rad/s, adam critic
# (lr 1e-3..1e-2), u_max null (defaults otherwise) and [90, 150, 90] (worse).
defaults:
  - override /robot: leg_balance
  - override /learner: mlp_actor_critic

sim_time: 120.0
env:
  dt: 0.01
learner:
  obs_center: equilibrium     # nets see x - x_eq
  action_offset: equilibrium  # u = tau_eq + u_max tanh(A(x)) + sigma n, tau_eq = holding torques
  u_max: [50.0, 100.0, 50.0]  # ankle, knee, hip (N*m around tau_eq); ankle < ~79 N*m ZMP limit
  obs_scale: [0.1, 0.1, 0.1, 1.0, 1.0, 1.0]  # rad, rad/s
  hidden: [64, 64]
  gamma: 0.95                 # horizon 0.2 s (open-loop time constants 0.12-0.33 s), V_max = 20
  critic_lr: 0.5              # normalized: each step removes about half of delta
  critic_lr_normalized: true
  actor_lr: 0.0003
  actor_trace: 0.9            # decay gamma*lambda_A = 0.855 per step
  sigma0: 0.3                 # sigma = 0.3 u_max = 15/30/15 N*m at V = 0
  failure_value: zero

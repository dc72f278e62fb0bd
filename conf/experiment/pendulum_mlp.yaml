# @package _global_
# The paper's pendulum task (robot, reward, failure |x| >= 0.3, u_max = 5, 120 s, dt = 0.01 s, as
# paper_pendulum.yaml) with the MLP actor-critic (learners/mlp_actor_critic.py) and the learner
# switches of pendulum_robust (gamma 0.98, normalized critic step, actor trace, larger sigma).
# Measured 2026-12-13 on this 2-core machine (two runs at once), with
#   .venv/bin/python -c "from framework.config import compose_train_config; from framework.trainer import train;
#   r=train(compose_train_config(['experiment=pendulum_mlp','num_seeds=20','log.progress=false','log.figures=false',
#   'log.members=0'])); print(sum(r.success()), r.failures.median(), r.wall_time)"
# seeds 0-19: success 6/20, median failures 69, wall 48 s; seeds 1000-1019 (seed=1000): success 10/20, median 37.
# Bimodal: a seed either balances after 17-40 failures (final V 47-50 of V_max = 50) or its actor drifts into
# a policy that fails every ~0.4 s (250-330 failures, final V 12-27). Tuned for ~25 min only; not robust yet.
defaults:
  - override /robot: pendulum
  - override /learner: mlp_actor_critic

sim_time: 120.0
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
  sigma0: 0.5                 # sigma = 0.5 * u_max = 2.5 N*m at V = 0 (pendulum_robust's sigma0)
  failure_value: zero         # terminal V(x') = 0: "next" (tried) loses the failure signal

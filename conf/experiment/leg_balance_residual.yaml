# @package _global_
# Balance the re-rooted Talos leg with a residual on the robot's LQR (USES THE MODEL): the MLP
# actor-critic's torque is added to u_LQR(x) = u_eq - K(x - x_eq) (learners/residual.py), so it
# starts as the LQR and learns a bounded correction. Other learner fields as experiment=leg_balance_mlp,
# with a small residual range and little exploration noise. Results: docs/results/.
defaults:
  - override /robot: leg_balance
  - override /learner: mlp_actor_critic

sim_time: 120.0
env:
  dt: 0.01
learner:
  action_offset: lqr          # u = u_LQR(x) + u_max tanh(A(x)) + sigma n
  obs_center: equilibrium     # nets see x - x_eq
  u_max: [10.0, 20.0, 10.0]   # ankle, knee, hip (N*m): the learned correction's range
  obs_scale: [0.03, 0.03, 0.03, 0.2, 0.2, 0.2]  # rad, rad/s: the start box
  hidden: [64, 64]
  gamma: 0.95
  critic_lr: 0.5
  critic_lr_normalized: true
  actor_lr: 0.0001
  actor_trace: 0.9
  sigma0: 0.05                # sigma = 0.05 u_max = 0.5/1/0.5 N*m at V = 0
  failure_value: zero

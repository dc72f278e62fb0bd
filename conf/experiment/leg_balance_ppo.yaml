# @package _global_
# Balance the re-rooted Talos leg (robot leg_balance) with PPO from TorchRL's parts (learners/ppo.py),
# model-free (no LQR inside): 16 robots per seed, starts Gaussian around upright (std: a quarter of
# the robot's start box), actions
# around the holding torques tau_eq (a constant, from the robot's equilibrium).
defaults:
  - override /robot: leg_balance
  - override /learner: ppo

sim_time: 120.0
num_envs: 16
starts:
  mode: gaussian            # N(0, (box/4)^2) around upright: mostly inside the balanced region
env:
  dt: 0.01
learner:
  action_offset: equilibrium  # u = tau_eq + a, a ~ TanhNormal over +-u_max
  u_max: [50.0, 100.0, 50.0]  # ankle, knee, hip (N*m around tau_eq)
  gamma: 0.98
  rollout_steps: 64
  minibatch_size: 256
  epochs: 4
  lr: 0.001
  init_std: 0.3

# @package _global_
# Balance the re-rooted Talos leg (robot leg_balance) model-free, with PPO from TorchRL's parts
# (learners/ppo.py; no LQR inside): 16 robots per seed, starts Gaussian around upright (std: a
# quarter of the robot's start box), actions around the holding torques tau_eq (a constant, from
# the robot's equilibrium). PPO explores and learns for the first 120 s (explore_until 0.5), then
# each seed runs its mean action on its 16 robots for the last 120 s without learning: the
# success rule (no failure in the last half) then asks whether the learned controller holds.
# Why: with exploration on to the end, the sampled actions' noise alone pushes the ZMP off the
# foot now and then (seeds 0-3, 120 s: 5 ZMP failures in 30 s of 64 robots with sampled actions,
# none with the mean action), so a seed's 16 robots rarely go 60 s without one.
# Tuned on seeds 0-11 (4-8 at a time); measured on unseen seeds in docs/results/learners/.
defaults:
  - override /robot: leg_balance
  - override /learner: ppo

sim_time: 240.0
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
  explore_until: 0.5          # learn for 120 s, then deploy the mean action for 120 s

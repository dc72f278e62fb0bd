# @package _global_
# Balance the re-rooted Talos leg model-free with PPO: learn 120 s, then deploy 120 s.
# Why each value: docs/guides/presets.md#leg_balance
defaults:
  - override /robot: leg_balance
  - override /learner: ppo

sim_time: 240.0
num_envs: 16
starts:
  mode: gaussian            # N(0, (box/4)^2) around upright: mostly inside the balanced region
learner:
  action_offset: equilibrium  # u = tau_eq + a, a ~ TanhNormal over +-u_max
  u_max: [50.0, 100.0, 50.0]  # ankle, knee, hip (N*m around tau_eq)
  gamma: 0.98
  minibatch_size: 256
  lr: 0.001
  init_std: 0.3
  explore_until: 0.5          # learn for 120 s, then deploy the mean action for 120 s

# @package _global_
# Balance the Talos leg on a foot that can tip, slide and lift (leg_stand), model-free with SAC,
# from wide starts where the LQR designed on the welded leg tips or unloads the foot; learn
# 240 s, then deploy the mean action 240 s. Why each value, and how far it is from its target:
# docs/guides/contact.md (learned balance on the contact)
defaults:
  - override /robot: leg_stand
  - override /learner: sac

sim_time: 480.0
num_envs: 4
starts:
  mode: uniform               # over the evaluation box: the learner meets the starts it is tested on
  low: [0, 0, 0, -0.09, -0.09, -0.09, 0, 0, 0, -0.6, -0.6, -0.6]
  high: [0, 0, 0, 0.09, 0.09, 0.09, 0, 0, 0, 0.6, 0.6, 0.6]
eval:
  low: [0, 0, 0, -0.09, -0.09, -0.09, 0, 0, 0, -0.6, -0.6, -0.6]   # 3x leg_balance's box on the leg
  high: [0, 0, 0, 0.09, 0.09, 0.09, 0, 0, 0, 0.6, 0.6, 0.6]        # the foot starts flat at rest
learner:
  action_offset: equilibrium  # u = tau_eq + a, a ~ TanhNormal over +-u_max
  u_max: [70.0, 200.0, 150.0] # ankle, knee, hip (N*m around tau_eq)
  gamma: 0.99                 # 0.98 until 2026-12-25: 1.20x and 1.24x the LQR's basin, 0.99 1.28x and 1.26x
  replay_ratio: 0.25          # one Adam step per control step, on the transitions of its 4 robots
  explore_until: 0.5          # learn for 240 s, then deploy the mean action for 240 s

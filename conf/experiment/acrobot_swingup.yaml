# @package _global_
# Spong's acrobot swung up by its elbow alone and held upright, model-free by SAC.
# Why each value: docs/guides/presets.md#acrobot_swingup
defaults:
  - override /robot: acrobot
  - override /learner: sac

robot:
  task: swingup
  swingup:
    reach_seconds: 20.0
    episode_seconds: 20.0
sim_time: 600.0
env:
  dt: 0.05
starts:
  mode: uniform
eval:
  seconds: 30.0

# @package _global_
# The paper's pendulum under the LQR baseline (learns nothing), 20 s.
# Why each value: docs/guides/presets.md#lqr_pendulum
defaults:
  - override /robot: pendulum
  - override /learner: lqr

sim_time: 20.0

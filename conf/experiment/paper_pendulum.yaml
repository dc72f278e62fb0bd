# @package _global_
# The seed paper's experiment (sec. III): its pendulum and learner, all at their defaults.
# Why each value: docs/guides/presets.md#paper_pendulum
defaults:
  - override /robot: pendulum
  - override /learner: rbf_actor_critic

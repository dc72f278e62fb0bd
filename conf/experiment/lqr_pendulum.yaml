# @package _global_
# The seed paper's pendulum under the LQR baseline (learners/lqr.py): no learning, 20 s.
# (learner=lqr on top of the default experiment=paper_pendulum is refused: that preset sets
# the RBF learner's gamma, critic_lr, ...; use this preset or ~experiment.)
defaults:
  - override /robot: pendulum
  - override /learner: lqr

sim_time: 20.0
env:
  dt: 0.01

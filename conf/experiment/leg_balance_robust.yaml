# @package _global_
# leg_balance's PPO on plants it does not know: every start on one of 16 plants whose link
# masses are 0.7-1.3x the model's, with one control period of latency; then tested on 16 other
# plants from the same ranges beside the LQR of the nominal model.
# Why each value: docs/guides/presets.md#leg_balance_robust
defaults:
  - leg_balance

robot:
  randomize:
    mass: [0.7, 1.3]          # each link's mass (and inertia) x U(0.7, 1.3)
    latency: 0.01             # one 10 ms period between an observation and its command
    plants: 16
    seed: 0
eval:
  perturb:
    mass: [0.7, 1.3]
    latency: 0.01
    plants: 16
    seed: 1                   # test plants other than the training ones

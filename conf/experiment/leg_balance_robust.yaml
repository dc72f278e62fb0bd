# @package _global_
# leg_balance's PPO as a residual on the nominal model's LQR, trained on plants it does not
# know: each start on one of 16 plants whose link masses are 0.7-1.3x the model's, one control
# period of latency, a new start from the box every 2 s while it learns; then tested on 16
# other plants from the same ranges beside that LQR. Why each value: docs/guides/presets.md
defaults:
  - leg_balance

starts:
  mode: uniform               # over the test box: the learner meets the starts it is tested on
  every: 2.0                  # s: a new start every 2 s (a truncation), ~120 starts per robot
  every_until: 0.4            # then none: the robots settle before the deployed half (0.5)
robot:
  randomize:
    mass: [0.7, 1.3]          # each link's mass (and inertia) x U(0.7, 1.3)
    latency: 0.01             # one 10 ms period between an observation and its command
    plants: 16
    seed: 0
learner:
  action_offset: lqr          # u = u_LQR(x) + a: a residual on the nominal model's LQR
eval:
  perturb:
    mass: [0.7, 1.3]
    latency: 0.01
    plants: 16
    seed: 1                   # test plants other than the training ones

# @package _global_
# experiment=leg_balance (PPO, model-free) trained with random pushes: a Poisson process of 0.5
# pushes per second per robot, each a generalized impulse p with every joint's entry uniform in
# +-1.5 N*m*s (dv = M(q)^-1 p, between two steps). They go on in the deployed half, so a seed
# succeeds only if its mean action survives every push its 16 robots get in the last 120 s.
# pinrl-disturbance --unit impulse measures the largest one-joint push it recovers from
# (docs/results/leg.md).
defaults:
  - leg_balance

pushes:
  rate: 0.5
  size: [1.5]

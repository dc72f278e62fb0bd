# @package _global_
# pendulum_ppo on plants it does not know: mass 0.7-1.3x, viscous and Coulomb friction, one
# period of latency; tested on 16 other plants from the same ranges beside the nominal LQR.
# Why each value: docs/guides/presets.md#pendulum_robust_model
defaults:
  - pendulum_ppo

robot:
  randomize:
    mass: [0.7, 1.3]
    damping: [0.0, 0.1]       # N*m*s/rad
    friction: [0.0, 0.2]      # N*m (Coulomb, smoothed over 0.05 rad/s)
    latency: 0.01
    plants: 16
    seed: 0
eval:
  perturb:
    mass: [0.7, 1.3]
    damping: [0.0, 0.1]
    friction: [0.0, 0.2]
    latency: 0.01
    plants: 16
    seed: 1

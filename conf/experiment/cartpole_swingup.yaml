# @package _global_
# Doya's (2000) cart-pole swing-up: the pole from anywhere on the circle to upright, the cart
# within its track, by SAC. Why each value: docs/guides/presets.md#cartpole_swingup
defaults:
  - override /robot: cartpole
  - override /learner: sac

robot:
  task: swingup
sim_time: 600.0
num_envs: 2
learner:
  replay_ratio: 0.5   # one Adam step per control step, on the transitions of both robots
env:
  dt: 0.05
starts:
  mode: uniform
eval:
  seconds: 20.0

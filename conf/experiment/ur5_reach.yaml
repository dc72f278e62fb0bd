# @package _global_
# A UR5 arm from example-robot-data, described only in YAML (robot=urdf), brings its tool to a
# target drawn at each start from a 10 cm box (a task command it observes), model-free (PPO).
# Why each value (tuned on seeds 100-103): docs/guides/your_robot.md
defaults:
  - override /robot: urdf
  - override /learner: ppo

robot:
  erd: ur5
  task: reach
  target: [0.6, 0.2, 0.3]         # m, world; the box's middle
  target_box: [0.05, 0.05, 0.05]  # half-widths (m): each start's target is drawn from it
  hold_tolerance: 0.01            # task_met: the tool within 1 cm over the last 5 s
  reward:
    frame_width: 0.03             # m: at 0.1 the reward hardly changed within 2 cm
    velocity: 0.5                 # restrains the wrists, which the tool's position leaves free
  failure:
    time_limit: 4.0               # each robot starts again (a new target) every 4 s
num_envs: 16
sim_time: 480.0
starts:
  mode: uniform               # over the box (±0.1 rad, ±0.5 rad/s) around the middle's posture
learner:
  action_offset: equilibrium  # u = tau* + a, tau* = RNEA(q*, 0, 0) at the middle's posture
  u_max: [40.0, 40.0, 40.0, 2.0, 2.0, 2.0]  # N*m around tau*: 5 on the wrists spun them past 3.2 rad/s
  explore_until: 0.5          # learn for 240 s, then deploy the mean action for 240 s
  gamma: 0.98
  minibatch_size: 256
  lr: 0.001
  init_std: 0.3

# The seed paper's inverted pendulum (robots/pendulum.py; schema PendulumConfig).
defaults:
  - pendulum_schema

name: pendulum
failure_angle: 0.3        # |x| >= 0.3 rad fails
reinit_state: [0.011, 0.001]
effort_limit: null        # null: the URDF's 5 N·m

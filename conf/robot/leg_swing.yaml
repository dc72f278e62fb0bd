# Fields, defaults and docstrings: pinrl-train --help-fields robot robot=leg_swing
defaults:
  - /schema_robot_leg_swing@_here_

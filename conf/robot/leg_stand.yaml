# Fields, defaults and docstrings: pinrl-train --help-fields robot robot=leg_stand
defaults:
  - /schema_robot_leg_stand@_here_

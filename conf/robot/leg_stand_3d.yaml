# Fields, defaults and docstrings: pinrl-train --help-fields robot robot=leg_stand_3d
defaults:
  - /schema_robot_leg_stand_3d@_here_

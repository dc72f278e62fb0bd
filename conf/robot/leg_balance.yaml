# Fields, defaults and docstrings: pinrl-train --help-fields robot robot=leg_balance
defaults:
  - /schema_robot_leg_balance@_here_

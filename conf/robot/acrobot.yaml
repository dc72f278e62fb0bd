# Fields, defaults and docstrings: pinrl-train --help-fields robot robot=acrobot
defaults:
  - /schema_robot_acrobot@_here_

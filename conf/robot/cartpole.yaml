# Fields, defaults and docstrings: pinrl-train --help-fields robot robot=cartpole
defaults:
  - /schema_robot_cartpole@_here_

# Fields, defaults and docstrings: pinrl-train --help-fields robot robot=pendulum
defaults:
  - /schema_robot_pendulum@_here_

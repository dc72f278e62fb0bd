# Fields, defaults and docstrings: pinrl-train --help-fields robot robot=urdf
# Any URDF (robot.urdf=PATH) or example-robot-data robot (robot.erd=NAME); docs/guides/your_robot.md
defaults:
  - /schema_robot_urdf@_here_

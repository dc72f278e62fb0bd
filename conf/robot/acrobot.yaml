# Fields, defaults and docstrings: pinrl-train --help-fields robot robot=acrobot
defaults:
  - acrobot_schema

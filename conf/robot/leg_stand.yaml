# Fields, defaults and docstrings: pinrl-train --help-fields robot robot=leg_stand
defaults:
  - leg_stand_schema

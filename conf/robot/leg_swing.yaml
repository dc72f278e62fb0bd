# Fields, defaults and docstrings: pinrl-train --help-fields robot robot=leg_swing
defaults:
  - leg_swing_schema

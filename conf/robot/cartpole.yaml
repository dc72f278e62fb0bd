# Fields, defaults and docstrings: pinrl-train --help-fields robot robot=cartpole
defaults:
  - cartpole_schema

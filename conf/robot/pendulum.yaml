# Fields, defaults and docstrings: pinrl-train --help-fields robot robot=pendulum
defaults:
  - pendulum_schema

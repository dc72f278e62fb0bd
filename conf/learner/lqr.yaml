# Fields, defaults and docstrings: pinrl-train --help-fields learner learner=lqr
defaults:
  - lqr_schema

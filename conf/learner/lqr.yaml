# Fields, defaults and docstrings: pinrl-train --help-fields learner learner=lqr
defaults:
  - /schema_learner_lqr@_here_

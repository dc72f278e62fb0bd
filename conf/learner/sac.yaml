# Fields, defaults and docstrings: pinrl-train --help-fields learner learner=sac
defaults:
  - /schema_learner_sac@_here_

# Fields, defaults and docstrings: pinrl-train --help-fields learner learner=reference
defaults:
  - /schema_learner_reference@_here_

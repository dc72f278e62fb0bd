# Fields, defaults and docstrings: pinrl-train --help-fields learner learner=ppo
defaults:
  - /schema_learner_ppo@_here_

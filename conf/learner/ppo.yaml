# Fields, defaults and docstrings: pinrl-train --help-fields learner learner=ppo
defaults:
  - ppo_schema

# Fields, defaults and docstrings: pinrl-train --help-fields learner learner=rbf_actor_critic
defaults:
  - rbf_actor_critic_schema

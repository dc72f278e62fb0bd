# Fields, defaults and docstrings: pinrl-train --help-fields learner learner=mlp_actor_critic
defaults:
  - mlp_actor_critic_schema

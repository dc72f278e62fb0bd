# Fields, defaults and docstrings: pinrl-train --help-fields learner learner=mlp_actor_critic
defaults:
  - /schema_learner_mlp_actor_critic@_here_

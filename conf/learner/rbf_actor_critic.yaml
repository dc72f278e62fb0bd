# Fields, defaults and docstrings: pinrl-train --help-fields learner learner=rbf_actor_critic
defaults:
  - /schema_learner_rbf_actor_critic@_here_

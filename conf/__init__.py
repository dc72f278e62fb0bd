"""Hydra config tree of pinrl (``config.yaml`` + groups robot/, learner/, experiment/)."""

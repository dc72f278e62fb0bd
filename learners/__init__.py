"""In-tree learners; importing this package registers them in ``framework.learner.LEARNERS``."""

from learners import lqr, mlp_actor_critic, ppo, rbf_actor_critic, reference, sac  # noqa: F401

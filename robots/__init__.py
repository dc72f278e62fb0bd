"""In-tree robot plugins; importing this package registers them in ``framework.robot.ROBOTS``."""

from robots import pendulum  # noqa: F401

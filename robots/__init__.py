"""In-tree robot plugins; importing this package registers them in ``framework.robot.ROBOTS``."""

from robots import acrobot, cartpole, leg_balance, leg_stand, leg_swing, pendulum, urdf, urdf_tasks  # noqa: F401, I001

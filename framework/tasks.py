"""The tasks a robot can carry, chosen by ``robot.task``.

A robot plugin's own class is its *balance* task: hold the equilibrium (every robot has it, and
a robot written for one task needs nothing more). Another task is a subclass of it, registered
on it with :func:`task` (e.g. :mod:`framework.swingup`'s swing-up); it overrides the hooks that
define a task: the starts, the reward, the failure, the observation, the start box and the
success measure (``task_error``), and the evaluation's goal (``upright``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from framework.errors import ConfigError

BALANCE = "balance"
"""The task every robot has: its own class."""
REFERENCE_LAWS = ("passive", "total")
"""The energy reference's pumping laws on an under-actuated robot (framework/control/energy.py)."""


@dataclass
class SwingUpConfig:
    """The swing-up task's fields (``robot.swingup.*``; used when ``robot.task=swingup``)."""

    start_rate: float = 2.0
    """|θ̇| bound (rad/s) of the starts on each wrapped joint: uniform starts and the test box."""
    upright_angle: float = 0.3
    """The upright region: every wrapped angle within this (rad) of upright ..."""
    upright_rate: float = 2.0
    """... and every wrapped rate within this (rad/s)."""
    reach_seconds: float = 10.0
    """The evaluation holds a start if the robot is upright from this time (s) to the end."""
    episode_seconds: float = 10.0
    """In training, each robot starts again (from ``starts``) this long after its start: a time
    limit, not a failure (Gymnasium's Pendulum-v1: 200 steps of 0.05 s)."""
    rate_cost: float = 0.005
    """c of the reward r = h(q) − c Σ θ̇² (h: the normalised height, 0 hanging, 1 upright)."""
    reference_gain: float = 1.0
    """k_E of the energy reference (framework/control/energy.py)."""
    reference_kp: float = 1.0
    """k_p of its PD on the actuated joints (under-actuated robots)."""
    reference_kd: float = 1.0
    """k_d of that PD."""
    reference_law: str = "passive"
    """The reference's pumping on an under-actuated robot: passive (Åström & Furuta 2000: the
    passive dofs' energy, through the actuated acceleration) or total (Spong 1996: the total
    energy, through the actuated rates)."""
    reference_catch: float = 0.0
    """Where its LQR takes over: 0, the upright region; > 0, where the LQR's cost-to-go
    δxᵀ S δx is below this (Spong 1996; for a small basin such as the acrobot's)."""
    reference_angle_weight: float = 1.0
    """The catch LQR's Q = diag(this on the angles, 1 on the rates), R = I."""

    def validate(self) -> None:
        """Refuse non-positive bounds and times, and negative costs and gains."""
        for name in (
            "start_rate",
            "upright_angle",
            "upright_rate",
            "reach_seconds",
            "episode_seconds",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"robot.swingup.{name}", v, "a finite number > 0")
        if not self.upright_angle < math.pi:
            raise ConfigError("robot.swingup.upright_angle", self.upright_angle, "0 < value < π")
        if self.reference_law not in REFERENCE_LAWS:
            raise ConfigError("robot.swingup.reference_law", self.reference_law,
                              ", ".join(REFERENCE_LAWS))  # fmt: skip
        if not (math.isfinite(self.reference_angle_weight) and self.reference_angle_weight > 0):
            raise ConfigError("robot.swingup.reference_angle_weight",
                              self.reference_angle_weight, "a finite number > 0")  # fmt: skip
        for name in ("rate_cost", "reference_gain", "reference_kp", "reference_kd",
                     "reference_catch"):  # fmt: skip
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"robot.swingup.{name}", v, "a finite number ≥ 0")


def task(base: type, name: str) -> Callable[[type], type]:
    """Class decorator: the decorated subclass of the robot class ``base`` is ``base``'s task
    ``name`` (``robot.task=name`` builds it)."""

    def decorator(cls: type) -> type:
        if not issubclass(cls, base):
            raise TypeError(f"task {name!r} of {base.__name__}: {cls.__name__} must subclass it")
        base.task_classes = {**base.task_classes, name: cls}
        return cls

    return decorator


def task_class(base: type, name: str, robot: str) -> type:
    """The class of task ``name`` of robot class ``base`` (registered as ``robot``); a
    ConfigError naming ``robot.task`` and listing its tasks if it has no such task."""
    tasks = {BALANCE: base, **base.task_classes}
    if name not in tasks:
        raise ConfigError("robot.task", name, f"a task of {robot}: {', '.join(tasks)}")
    return tasks[name]

"""The seed paper's inverted pendulum (sec. III): m l² ẍ = m g l sin x + u, x = 0 upright.

Tasks: balance (the paper's) and swingup (Doya 2000, :class:`PendulumSwingUp`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
import torch

from framework.robot import ROBOTS, Robot, RobotConfig, load_urdf
from framework.swingup import SwingUp
from framework.tasks import task

URDF = Path(__file__).with_name("pendulum.urdf")


@dataclass
class PendulumConfig(RobotConfig):
    """The paper's pendulum task."""

    name: str = "pendulum"
    urdf: str = str(URDF)
    """URDF of the pendulum (m = l = 1, effort limit 5 N·m)."""
    failure_angle: float = 0.3
    """|x| ≥ this (rad) is a failure."""
    reinit_state: list[float] = field(default_factory=lambda: [0.011, 0.001])
    """[x, ẋ] at the start and after each failure."""


@ROBOTS.register("pendulum")
class Pendulum(Robot):
    """Inverted pendulum; reward r = (cos x − cos x_f)/(1 − cos x_f), failure |x| ≥ x_f."""

    config_class = PendulumConfig

    def build_model(self) -> pin.Model:
        """The shipped URDF through Pinocchio's parser."""
        return load_urdf(self.cfg.urdf)

    def initial_state(self) -> tuple[torch.Tensor, torch.Tensor]:
        """[x, ẋ] = reinit_state (the paper starts where it re-initialises)."""
        x, xdot = self.cfg.reinit_state
        return torch.tensor([x], dtype=torch.float64), torch.tensor([xdot], dtype=torch.float64)

    def start_box(self) -> tuple[list[float], list[float]]:
        """|x| ≤ x_f − 0.05 rad (0.25 at the paper's 0.3), |ẋ| ≤ 1 rad/s: the region the
        paper's re-initial state leads to before a failure, and the LQR almost all holds."""
        high = [self.cfg.failure_angle - 0.05, 1.0]
        return [-h for h in high], high

    def reward(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """r = (cos x − cos x_f)/(1 − cos x_f): 1 upright, 0 at the failure angle."""
        cos_f = math.cos(self.cfg.failure_angle)
        # torch's cos (numpy's rounds differently), the rest in numpy: the same two roundings
        # at a fraction of torch's per-op cost
        cos_x = torch.cos(q).numpy()[:, 0]
        return torch.from_numpy((cos_x - cos_f) / (1.0 - cos_f))

    def failure(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """|x| ≥ x_f (numpy on a view: an exact predicate at a fraction of torch's cost)."""
        return torch.from_numpy(np.abs(q.numpy()[:, 0]) >= self.cfg.failure_angle)

    def state_names(self) -> list[str]:
        """The paper's names: angle x and velocity ẋ."""
        return ["x", "x_dot"]

    def action_names(self) -> list[str]:
        """The torque u."""
        return ["u"]


@task(Pendulum, "swingup")
class PendulumSwingUp(SwingUp, Pendulum):
    """Doya's (2000) swing-up of the paper's pendulum: u_max = 5 N·m < m g l = 9.81 N·m, so it
    is pumped up, not lifted; from hanging (or anywhere on the circle) to upright and held."""

    def height(self, q: torch.Tensor) -> torch.Tensor:
        """h = (1 + cos x)/2: P = m g l cos x normalised between hanging and upright."""
        return 0.5 * (1.0 + torch.cos(q[:, 0]))

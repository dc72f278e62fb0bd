"""example-robot-data's double pendulum, fully actuated, balanced upright (q = 0 is up).

Registered with pinrl through the ``pinrl.robots`` entry point in this package's
pyproject.toml; nothing in pinrl names it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import pinocchio as pin
import torch
from example_robot_data.robots_loader import DoublePendulumLoader

from framework.robot import Robot, RobotConfig, load_urdf


@dataclass
class DoublePendulumConfig(RobotConfig):
    """Balance both links of the double pendulum upright."""

    name: str = "double_pendulum"
    effort_limit: float | None = 0.5
    """Torque bound of both joints in N·m (the URDF declares none; gravity peaks near 0.75)."""
    failure_angle: float = 0.3
    """A link tilted |angle from vertical| ≥ this (rad) is a failure."""
    reinit_state: list[float] = field(default_factory=lambda: [0.011, 0.0, 0.001, 0.0])
    """[q1, q2, v1, v2] at the start and after each failure."""


class DoublePendulum(Robot):
    """Upright double pendulum; reward the mean over links of (cos θ − cos θ_f)/(1 − cos θ_f)."""

    config_class = DoublePendulumConfig

    def build_model(self) -> pin.Model:
        """The URDF shipped by example-robot-data (q = 0: both links straight up)."""
        return load_urdf(DoublePendulumLoader().df_path, field="robot (example-robot-data)")

    def initial_state(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(q, v) = reinit_state."""
        s = torch.tensor(self.cfg.reinit_state, dtype=torch.float64)
        return s[:2], s[2:]

    def equilibrium(self) -> tuple[list[float], list[float]]:
        """Upright at rest; pinrl adds the RNEA holding torque (~1e-5 N·m: the links' CoMs are
        slightly off their axes)."""
        return [0.0, 0.0], [0.0, 0.0]

    def link_angles(self, q: torch.Tensor) -> torch.Tensor:
        """[B, 2]: angle of each link from the vertical, θ1 = q1 and θ2 = q1 + q2."""
        return torch.stack((q[:, 0], q[:, 0] + q[:, 1]), dim=-1)

    def reward(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """1 with both links upright, 0 when one reaches the failure angle."""
        cos_f = math.cos(self.cfg.failure_angle)
        return ((torch.cos(self.link_angles(q)) - cos_f) / (1.0 - cos_f)).mean(-1)

    def failure(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """Either link at or past the failure angle."""
        return (self.link_angles(q).abs() >= self.cfg.failure_angle).any(-1)

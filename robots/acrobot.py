"""The acrobot of Spong (1995), balanced upright by its elbow alone.

q = (shoulder, elbow), both 0 with the two links straight up; the shoulder is passive, the
elbow is the actuator (``actuated_joints: [elbow]``, |τ| ≤ 20 N·m). Parameters are Spong's
(m1 = m2 = 1 kg, l1 = 1 m, l2 = 2 m, lc1 = 0.5 m, lc2 = 1 m, I1 = 0.083, I2 = 0.33 kg·m²,
g = 9.8 m/s²). The task is the balancing phase of his swing-up: hold the links upright.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import pinocchio as pin
import torch

from framework.robot import ROBOTS, Robot, RobotConfig, load_urdf
from framework.swingup import SwingUp
from framework.tasks import SwingUpConfig, task

URDF = Path(__file__).with_name("acrobot.urdf")
GRAVITY = 9.8
"""m/s², Spong's g."""


@dataclass
class AcrobotConfig(RobotConfig):
    """The acrobot balancing task."""

    name: str = "acrobot"
    actuated_joints: list[str] | None = field(default_factory=lambda: ["elbow"])
    """Only the elbow has a motor; the shoulder is passive."""
    urdf: str = str(URDF)
    """URDF of the acrobot (Spong 1995)."""
    failure_angle: float = 0.5
    """The first link's |q1| or the second link's absolute |q1 + q2| ≥ this (rad) fails."""
    reinit_state: list[float] = field(default_factory=lambda: [0.011, 0.0, 0.001, 0.0])
    """(q1, q2, q̇1, q̇2) at the start and after each failure."""
    swingup: SwingUpConfig = field(default_factory=lambda: SwingUpConfig(
        reference_law="total", reference_gain=5.0, reference_kp=50.0, reference_kd=5.0,
        reference_catch=1e4, reference_angle_weight=10.0))  # fmt: skip
    """The swing-up task's fields; the energy reference is Spong's (1996) with its LQR catch
    on the cost-to-go (Q = diag(10, 10, 1, 1)), the gains of Drake's acrobot example
    (k_E 5, k_p 50, k_d 5, cost-to-go 10⁴ at dt 0.05 s; docs/guides/presets.md)."""


@ROBOTS.register("acrobot")
class Acrobot(Robot):
    """Hold both links upright; r = ½ r_1 + ½ r_2 on the links' absolute angles."""

    config_class = AcrobotConfig

    def build_model(self) -> pin.Model:
        """The shipped URDF, with Spong's g."""
        return load_urdf(self.cfg.urdf, gravity=GRAVITY)

    def initial_state(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(q, v) = reinit_state."""
        s = torch.tensor(self.cfg.reinit_state, dtype=torch.float64)
        return s[:2], s[2:]

    def link_angles(self, q: torch.Tensor) -> torch.Tensor:
        """Absolute angles [B, 2] of the two links from upright: (q1, q1 + q2)."""
        return torch.stack((q[:, 0], q[:, 0] + q[:, 1]), dim=-1)

    def start_box(self) -> tuple[list[float], list[float]]:
        """|q1| ≤ 0.02 rad, |q2| ≤ 0.04 rad, |q̇| ≤ 0.05 rad/s around upright at rest: the
        acrobot's LQR (Q = I, R = I) holds 97 % of it (its basin is small, and not limited by
        the torque: it is the same at 20, 50 and 200 N·m)."""
        high = [0.02, 0.04, 0.05, 0.05]
        return [-h for h in high], high

    def reward(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """r = mean over the links of (cos φ − cos φ_f)/(1 − cos φ_f): 1 upright, 0 at failure."""
        cos_f = math.cos(self.cfg.failure_angle)
        return ((torch.cos(self.link_angles(q)) - cos_f) / (1.0 - cos_f)).mean(-1)

    def failure(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """A link's absolute angle |φ| ≥ failure_angle."""
        return (self.link_angles(q).abs() >= self.cfg.failure_angle).any(-1)


@task(Acrobot, "swingup")
class AcrobotSwingUp(SwingUp, Acrobot):
    """Spong's (1995) task: from hanging, the elbow alone swings both links up to upright."""

    def height(self, q: torch.Tensor) -> torch.Tensor:
        """h = ½ + (1.5 cos q1 + cos(q1 + q2))/5: P = g ((m1 lc1 + m2 l1) cos q1 + m2 lc2
        cos(q1 + q2)) with Spong's m1 = m2 = 1, l1 = 1, lc1 = 0.5, lc2 = 1, normalised."""
        return 0.5 + (1.5 * torch.cos(q[:, 0]) + torch.cos(q[:, 0] + q[:, 1])) / 5.0

"""The cart-pole of Barto, Sutton & Anderson (1983): a force on the cart balances a passive pole.

The standard under-actuated benchmark: q = (cart position x, pole angle θ), θ = 0 upright; only
the slider is actuated (``actuated_joints: [slider]``, |F| ≤ 10 N), the pole hinge is passive.
Parameters (cart 1.0 kg, pole 0.1 kg, half-length 0.5 m, g = 9.8 m/s²) and the failure
(|x| ≥ 2.4 m or |θ| ≥ 12°) are the paper's; its friction is left out, as in Gymnasium's CartPole.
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

URDF = Path(__file__).with_name("cartpole.urdf")
GRAVITY = 9.8
"""m/s², the paper's g."""


@dataclass
class CartPoleConfig(RobotConfig):
    """The cart-pole balancing task."""

    name: str = "cartpole"
    actuated_joints: list[str] | None = field(default_factory=lambda: ["slider"])
    """The force acts on the cart only; the pole hinge is passive."""
    urdf: str = str(URDF)
    """URDF of the cart-pole (Barto, Sutton & Anderson 1983)."""
    track: float = 2.4
    """|x| ≥ this (m) is a failure: the cart left the track."""
    failure_angle: float = 0.20943951023931956
    """|θ| ≥ this (rad, 12°) is a failure."""
    reinit_state: list[float] = field(default_factory=lambda: [0.0, 0.011, 0.0, 0.001])
    """(x, θ, ẋ, θ̇) at the start and after each failure."""
    swingup: SwingUpConfig = field(default_factory=lambda: SwingUpConfig(
        reference_gain=20.0, reference_kp=4.0, reference_kd=4.0))  # fmt: skip
    """The swing-up task's fields; the energy reference's gains measured to swing up from every
    start of the test box within the track (docs/guides/presets.md)."""


@ROBOTS.register("cartpole")
class CartPole(Robot):
    """Balance the pole on the cart; r = ½ r_θ + ½ r_x, each 1 at the centre, 0 at failure."""

    config_class = CartPoleConfig

    def build_model(self) -> pin.Model:
        """The shipped URDF, with the paper's g."""
        return load_urdf(self.cfg.urdf, gravity=GRAVITY)

    def initial_state(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(q, v) = reinit_state."""
        s = torch.tensor(self.cfg.reinit_state, dtype=torch.float64)
        return s[:2], s[2:]

    def start_box(self) -> tuple[list[float], list[float]]:
        """|x| ≤ 0.5 m, |θ| ≤ 0.1 rad, |ẋ| ≤ 0.5 m/s, |θ̇| ≤ 0.5 rad/s around upright at rest."""
        high = [0.5, 0.1, 0.5, 0.5]
        return [-h for h in high], high

    def reward(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """r = ½ (cos θ − cos θ_f)/(1 − cos θ_f) + ½ (1 − (x/x_f)²), in [0, 1] until failure."""
        cos_f = math.cos(self.cfg.failure_angle)
        r_pole = (torch.cos(q[:, 1]) - cos_f) / (1.0 - cos_f)
        r_cart = 1.0 - (q[:, 0] / self.cfg.track).square()
        return 0.5 * (r_pole + r_cart)

    def failure(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """|x| ≥ track or |θ| ≥ failure_angle."""
        return (q[:, 0].abs() >= self.cfg.track) | (q[:, 1].abs() >= self.cfg.failure_angle)

    def state_names(self) -> list[str]:
        """x, θ and their rates."""
        return ["x", "theta", "x_dot", "theta_dot"]

    def action_names(self) -> list[str]:
        """The force F on the cart (N)."""
        return ["F"]


@task(CartPole, "swingup")
class CartPoleSwingUp(SwingUp, CartPole):
    """Doya's (2000) second task: the pole swung up from hanging by the cart's force and
    balanced, the cart within its track (Barto, Sutton & Anderson's parameters, as his)."""

    def height(self, q: torch.Tensor) -> torch.Tensor:
        """h = (1 + cos θ)/2: the pole's P = m g l_c cos θ normalised (the cart's is constant)."""
        return 0.5 * (1.0 + torch.cos(q[:, 1]))

    def failure(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """|x| ≥ track: the cart left its track (the pole may be at any angle)."""
        return q[:, 0].abs() >= self.cfg.track

"""The config of ``robot=leg_balance`` (and of the robots built on it): which foot, which
bounds, which posture. Its own module so that the posture solver (robots/one_leg.py) reads it
without importing the robot."""

from __future__ import annotations

from dataclasses import dataclass, field

from robots.leg_chain import LegChainConfig


@dataclass
class LegBalanceConfig(LegChainConfig):
    """Balance the re-rooted leg chain upright on its foot."""

    name: str = "leg_balance"
    sole_frame: str | None = None
    """Source frame on the sole defining the ground; null: the foot's frame named *sole*."""
    ankle_height: float | None = None
    """Ankle above the ground in m, with the source's world axes, instead of a sole frame."""
    support: list[float] = field(default_factory=lambda: [-0.1, 0.1])
    """[heel, toe] in m along x from the ankle: the ZMP must stay inside (Talos's 0.21 m foot)."""
    tilt_bound: float = 0.3
    """Top-body tilt from upright (rad) at which the state fails; also the reward's scale."""
    com_bound: float = 0.1
    """|CoM x| from above the ankle (m) at which the state fails; also the reward's scale."""
    limit_margin: float = 0.0
    """q within this (rad) of a source position limit is a failure."""
    reinit_offset: list[float] = field(default_factory=lambda: [0.011, 0, 0, 0.001, 0, 0])
    """(δq, δv) from upright at the start and after a failure, model order (ankle, knee, hip)."""
    reward_com_weight: float = 0.5
    """w of r = (1 − w)·r_tilt + w·r_com."""
    one_leg_posture: bool = True
    """Solve hip and ankle roll (leg_left_2_joint, leg_left_6_joint, or the configured names) so
    the whole robot's CoM is over the stance sole along y, keeping the torso's roll (ankle roll =
    −hip roll); false: the reference posture as given (the old behaviour)."""
    hip_roll_joint: str | None = None
    """Source joint solved as the stance hip's roll (one_leg_posture); null: the kept hip's
    parent joint (Talos's left leg: leg_left_2_joint)."""
    ankle_roll_joint: str | None = None
    """Source joint solved as the stance ankle's roll (one_leg_posture); null: the kept ankle's
    only child joint (Talos's left leg: leg_left_6_joint)."""

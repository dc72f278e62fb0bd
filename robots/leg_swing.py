"""A humanoid's leg hanging from its fixed pelvis: reach and hold a target posture.

The leg chain of robots/leg_chain.py (Talos's left hip pitch, knee, ankle pitch by default) with
every other joint, the free-flyer root included, locked at the posture: the pelvis hangs in the
air where the posture puts it and the leg swings below it. The thigh, shank and foot (with the
locked links between the kept joints) are the moving bodies; their masses, inertias and the
joints' armature, position, velocity and effort limits are the source's (``buildReducedModel``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import torch

from framework.errors import ConfigError
from framework.robot import ROBOTS, Robot
from robots.leg_chain import (
    LegChainConfig,
    check_state,
    limit_failure,
    load_source,
    locked_joints,
    reduced_model,
    source_geometry,
    vector,
)


@dataclass
class LegSwingConfig(LegChainConfig):
    """The leg swing task: from hanging to the target posture, held."""

    name: str = "leg_swing"
    target: list[float] = field(default_factory=lambda: [-0.4, 0.8, -0.4])
    """Target joint angles q* in rad, in the order of ``joints`` (hip, knee, ankle)."""
    initial_state: list[float] = field(default_factory=lambda: [0.0, 0.05, 0.0, 0.0, 0.0, 0.0])
    """(q, v) at the start: hanging, the knee bent 0.05 rad off its 0 rad lower limit."""
    reinit_state: list[float] | None = None
    """(q, v) after a failure; null: the initial state."""
    reward_width: float = 0.5
    """s_q in rad of the reward exp(−‖q − q*‖²/(2 s_q²) − ‖v‖²/(2 s_v²))."""
    reward_velocity_width: float | None = 2.0
    """s_v in rad/s of the reward's velocity term; null: no velocity term."""
    limit_margin: float = 0.0
    """q within this (rad) of a URDF position limit is a failure."""
    hold_tolerance: float = 0.0872664626
    """The posture is held if max_j |q_j − q*_j|, averaged over the last 5 s, is at most this
    (rad; 5°): summary.json's task_met."""


@ROBOTS.register("leg_swing")
class LegSwing(Robot):
    """Reach q* from hanging: r = exp(−‖q − q*‖²/(2 s_q²) − ‖v‖²/(2 s_v²)), 1 only at rest at q*.

    Failure: a joint beyond its URDF position limits (less ``limit_margin``) or faster than its
    URDF velocity limit.
    """

    config_class = LegSwingConfig

    def __init__(self, cfg: LegSwingConfig):
        super().__init__(cfg)
        n, margin = self.model.nq, cfg.limit_margin
        for name in ("reward_width", "reward_velocity_width"):
            width = getattr(cfg, name)
            if width is not None and not (np.isfinite(width) and width > 0):
                raise ConfigError(f"robot.{name}", width, "a finite number > 0")
        self.target = vector(cfg.target, n, "robot.target")
        check_state(self.model, "robot.target", cfg.target, self.target, np.zeros(n), margin)
        self._initial = vector(cfg.initial_state, 2 * n, "robot.initial_state")
        reinit = cfg.initial_state if cfg.reinit_state is None else cfg.reinit_state
        self._reinit = vector(reinit, 2 * n, "robot.reinit_state")
        for name, x in (
            ("robot.initial_state", self._initial),
            ("robot.reinit_state", self._reinit),
        ):
            check_state(self.model, name, x.tolist(), x[:n], x[n:], margin)
        self._target_t = torch.from_numpy(self.target)
        if not (np.isfinite(cfg.hold_tolerance) and cfg.hold_tolerance > 0):
            raise ConfigError("robot.hold_tolerance", cfg.hold_tolerance, "a number > 0 (rad)")
        self.task_tolerance = float(cfg.hold_tolerance)

    def build_model(self) -> pin.Model:
        """The source with every joint but the kept chain locked at the posture."""
        self.source = load_source(self.cfg)
        return reduced_model(self.source)

    def geometry_models(self) -> tuple[pin.GeometryModel, pin.GeometryModel]:
        """The source's meshes on the reduced model (for pinrl-animate), locked as the model is."""
        src = self.source
        _, (visual, collision) = pin.buildReducedModel(
            src.model, list(source_geometry(src)), locked_joints(src), src.posture
        )
        return visual, collision

    def initial_state(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``initial_state`` split into (q, v)."""
        return _split(self._initial, self.model.nq)

    def reinit_state(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``reinit_state`` (or the initial state) split into (q, v)."""
        return _split(self._reinit, self.model.nq)

    def equilibrium(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q*, 0, τ*) with τ* = RNEA(q*, 0, 0), the gravity torques holding the target."""
        v = np.zeros(self.model.nv)
        tau = pin.rnea(self.model, self.model.createData(), self.target, v, v)
        return self.target.copy(), v, tau.copy()

    def start_box(self) -> tuple[list[float], list[float]]:
        """±0.2 rad and ±1 rad/s on every joint around the target q*."""
        nv = self.model.nv
        high = [0.2] * nv + [1.0] * nv
        return [-h for h in high], high

    def reward(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """r = exp(−‖q − q*‖²/(2 s_q²) − ‖v‖²/(2 s_v²)) (no v term if s_v is null)."""
        cfg = self.cfg
        exponent = ((q - self._target_t) ** 2).sum(-1) / (2 * cfg.reward_width**2)
        if cfg.reward_velocity_width is not None:
            exponent = exponent + (v**2).sum(-1) / (2 * cfg.reward_velocity_width**2)
        return torch.exp(-exponent)

    def task_error(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """max_j |q_j − q*_j| in rad: the largest joint-angle error from the target posture."""
        return (q - self._target_t).abs().amax(-1)

    def failure(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """A URDF position limit (less the margin) or velocity limit exceeded."""
        return torch.from_numpy(
            limit_failure(self.model, q.numpy(), v.numpy(), self.cfg.limit_margin)
        )

    def state_names(self) -> list[str]:
        """q_<label> then v_<label> (q_hip_pitch, …)."""
        labels = self.source.labels
        return [f"q_{x}" for x in labels] + [f"v_{x}" for x in labels]

    def action_names(self) -> list[str]:
        """u_<label>: the joint torques."""
        return [f"u_{x}" for x in self.source.labels]


def _split(x: np.ndarray, n: int) -> tuple[torch.Tensor, torch.Tensor]:
    t = torch.tensor(x, dtype=torch.float64)
    return t[:n].clone(), t[n:].clone()

"""The leg chain standing on a free foot: it can tip about its heel or toe, slide and lift.

``leg_balance``'s re-rooted Talos leg (:mod:`robots.leg_balance`) with its stance foot
unwelded: the foot is a body on a planar floating base in the sagittal x-z plane,

    ground ─ foot_x (prismatic x) ─ foot_z (prismatic z) ─ foot_pitch (revolute y) ─ foot
         ─ ankle pitch ─ shank ─ knee ─ thigh ─ hip pitch ─ top

with the foot's frame the sole's, under the ankle (q_foot = 0: flat on the ground, as in
leg_balance, with its ``one_leg_posture``: upright puts the CoM over the sole in x and y). The
base's three dofs are passive; the sole touches the ground z = 0 at its four corners ([heel, toe]
× ±width/2), point contacts with Coulomb friction solved by
:class:`framework.contact.ContactDynamics` (velocity-level stepping, Pinocchio's ADMM).

While the foot sticks flat, the leg moves exactly as leg_balance's (the contact carries the
base's load); upright with τ = τ_eq is the same equilibrium. The contact-free ABA of this model
is not its dynamics: ``lqr`` and ``pinrl-linearize`` do not apply to it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
import pinocchio as pin
import torch

from framework.contact import ContactDynamics, FirstStep, contact_points
from framework.contact_batch import CONTACT_SOLVERS, contact_dynamics
from framework.errors import ConfigError
from framework.robot import ROBOTS, Robot, state_version
from robots.leg_balance import LegBalance, LegBalanceConfig, balance_reward
from robots.leg_chain import DEFAULT_JOINTS, limit_failure
from robots.leg_kinematics import tilt_cosine

BASE = ("foot_x", "foot_z", "foot_pitch")
"""The planar base's joints (passive), in model order: the foot's pose in the x-z plane."""
CORNERS = ("heel_left", "heel_right", "toe_left", "toe_right")
"""The sole's corner frames added to the foot: (support[0] | support[1], ±sole_width/2, 0)."""


@dataclass
class LegStandConfig(LegBalanceConfig):
    """Balance the Talos leg upright on a foot that can tip, slide and lift."""

    name: str = "leg_stand"
    actuated_joints: list[str] | None = field(default_factory=lambda: list(DEFAULT_JOINTS))
    """The leg's joints (hip, knee, ankle pitch); the foot's planar base is passive."""
    sole_width: float = 0.13
    """Width of the sole in m across y (the corners at ±width/2 beside the ankle)."""
    contact_frames: list[str] = field(default_factory=lambda: list(CORNERS))
    """Frames on the foot touching the ground, each a point contact: the sole's corners."""
    friction: float = 0.8
    """Coulomb friction coefficient μ of the sole on the ground."""
    contact_dt: float = 0.005
    """Longest contact step in s: each env sub-step is split into steps of at most this."""
    contact_solver: str = "batched"
    """``batched``: every robot's contact step in one call (framework/contact_batch.py; where
    its C solver is not built, ``pinocchio``'s); ``pinocchio``: Pinocchio's ADMM robot by robot
    (the reference). They agree to the solver tolerance."""
    contact_tolerance: float = 1e-8
    """The contact solver's absolute tolerance on its primal (N·s) and dual (m/s) residuals."""
    contact_iterations: int = 500
    """The contact solver's iterations at most per step; a step that stops short of the
    tolerance is counted (summary.json: ``contact_unconverged``)."""
    tip_bound: float = 0.05
    """|foot pitch| (rad) at which the state fails: the foot tips about its heel or toe."""
    lift_bound: float = 0.005
    """Height (m) of the sole's lowest contact point above the ground at which the state fails."""


@ROBOTS.register("leg_stand")
class LegStand(Robot):
    """Balance upright on a free foot; fails tilted, CoM off the foot, at a joint limit, with
    the foot tipped (|pitch| ≥ tip_bound), lifted (lowest corner ≥ lift_bound) or unloaded.

    Reward as leg_balance's, with the CoM's x measured from the foot's origin (under the ankle).
    Sensors, at the start of each period under the held τ: the whole robot's CoM x and z, the
    normal forces under the heel and under the toe and their centre of pressure x (world), and
    the foot's pitch. The forces are one contact step (``contact_dt``) from that state, impulse
    over time, by a probe of their own: the stepper's forces belong to the previous period.
    """

    config_class = LegStandConfig
    linearizable = False  # its dynamics are the contact solver's, not the model's ABA

    def __init__(self, cfg: LegStandConfig):
        super().__init__(cfg)
        for name in ("sole_width", "contact_dt", "tip_bound", "lift_bound", "contact_tolerance"):
            value = getattr(cfg, name)
            if not (isinstance(value, float | int) and math.isfinite(value) and value > 0):
                raise ConfigError(f"robot.{name}", value, "a finite number > 0")
        if cfg.contact_solver not in CONTACT_SOLVERS:
            allowed = ", ".join(CONTACT_SOLVERS)
            raise ConfigError("robot.contact_solver", cfg.contact_solver, allowed)
        if not (isinstance(cfg.contact_iterations, int) and cfg.contact_iterations > 0):
            raise ConfigError("robot.contact_iterations", cfg.contact_iterations, "an integer > 0")
        points = contact_points(self.model, cfg.contact_frames, "robot.contact_frames")
        for name, (joint, _) in zip(cfg.contact_frames, points, strict=True):
            if joint != self.foot_joint:
                raise ConfigError("robot.contact_frames", name, f"frames on the foot: {CORNERS}")
        self._points = np.array([p.translation for _, p in points])  # [n, 3] in the foot frame
        self._heel = self._points[:, 0] < 0
        self._memo = FirstStep()  # the probe's step is the env stepper's first: solved once
        self._probe = self.make_dynamics(1, max_step=None)
        n, nb, nl = self.model.nq, len(BASE), self.welded.model.nq
        self.q_up = np.concatenate((np.zeros(nb), self.welded.q_up))
        leg = self.welded._reinit  # (δq, δv) of the leg, upright included: the foot is at rest
        self._reinit = np.zeros(2 * n)
        self._reinit[nb:n], self._reinit[n + nb :] = leg[:nl], leg[nl:]
        self._r_up = self.welded._r_up
        self._cache: tuple | None = None

    def build_model(self) -> pin.Model:
        """leg_balance's chain (its model: :attr:`welded`) on the planar base, and the corners."""
        cfg = self.cfg
        shared = {f.name: getattr(cfg, f.name) for f in fields(LegBalanceConfig)}
        shared.update(name="leg_balance", actuated_joints=None)
        self.welded = LegBalance(LegBalanceConfig(**shared))
        """The same leg with the foot welded to the ground (leg_balance)."""
        welded = self.welded.model
        model = pin.Model()
        model.name = welded.name.replace("stance_leg", "standing_leg")
        joint = 0
        for name, joint_model in zip(BASE, (pin.JointModelPX(), pin.JointModelPZ(),
                                            pin.JointModelRY()), strict=True):  # fmt: skip
            joint = model.addJoint(joint, joint_model, pin.SE3.Identity(), name)
        self.foot_joint = joint
        model.appendBodyToJoint(joint, self.welded.foot, pin.SE3.Identity())
        for j in range(1, welded.njoints):  # the welded chain, its parent shifted onto the foot
            iv = slice(j - 1, j)  # nq = nv = 1 per joint
            added = model.addJoint(
                joint + welded.parents[j], welded.joints[j], welded.jointPlacements[j],
                welded.names[j], welded.effortLimit[iv], welded.upperVelocityLimit[iv],
                welded.lowerPositionLimit[iv], welded.upperPositionLimit[iv],
            )  # fmt: skip
            model.appendBodyToJoint(added, welded.inertias[j], pin.SE3.Identity())
        model.lowerVelocityLimit = -model.upperVelocityLimit  # pin 4 sets lower = +upper
        model.armature = np.concatenate((np.zeros(len(BASE)), welded.armature))
        heel, toe = cfg.support
        half = cfg.sole_width / 2
        for name, (x, y) in zip(CORNERS, [(heel, half), (heel, -half), (toe, half), (toe, -half)],
                                strict=True):  # fmt: skip
            placement = pin.SE3(np.eye(3), np.array([x, y, 0.0]))
            model.addFrame(pin.Frame(name, joint, placement, pin.FrameType.OP_FRAME))
        return model

    def make_dynamics(self, batch_size: int, parallel_threshold: int = 64,
                      max_step: float | None = -1.0) -> ContactDynamics:  # fmt: skip
        """The contact stepper (``contact_solver``, steps of at most ``contact_dt``)."""
        cfg = self.cfg
        return contact_dynamics(
            self.model, cfg.contact_frames, batch_size, cfg.friction, solver=cfg.contact_solver,
            max_step=cfg.contact_dt if max_step == -1.0 else max_step,
            tolerance=cfg.contact_tolerance, max_iterations=cfg.contact_iterations,
            memo=self._memo,
        )  # fmt: skip

    def check_period(self, dt: float) -> None:
        """``contact_dt`` must divide the period ``dt``: a period is k whole contact steps."""
        k = dt / self.cfg.contact_dt
        if round(k) < 1 or abs(k - round(k)) > 1e-9 * k:
            allowed = f"a step that divides the control period {dt:g} s (it / k, k = 1, 2, …)"
            raise ConfigError("robot.contact_dt", self.cfg.contact_dt, allowed)

    def geometry_models(self) -> tuple[pin.GeometryModel, pin.GeometryModel]:
        """leg_balance's meshes moved onto the foot and the chain (pinrl-animate)."""
        out = []
        for geometry in self.welded.geometry_models():
            for g in geometry.geometryObjects:  # the foot's frame is the world's at q_foot = 0
                g.parentJoint += self.foot_joint
            out.append(geometry)
        return tuple(out)

    # --- kinematics, batched ----------------------------------------------------------------
    def _state_kinematics(self, q: torch.Tensor) -> tuple[np.ndarray, ...]:
        """(cos tilt [B], CoM [B, 3], contact x [B, n], contact z [B, n]) in the world, from
        leg_balance's batched kinematics moved by the foot's pose; cached for the same q."""
        if self._cache is not None and self._cache[0] is q and self._cache[1] == state_version(q):
            return self._cache[2]
        qn = q.numpy()
        b, nb = len(qn), len(BASE)
        com, top = self.welded.kinematics.com_and_top(qn[:, nb:])  # in the foot's frame
        cos, sin = np.cos(qn[:, 2]), np.sin(qn[:, 2])
        rot = np.zeros((b, 3, 3))  # R_y(pitch)
        rot[:, 0, 0], rot[:, 0, 2], rot[:, 1, 1] = cos, sin, 1.0
        rot[:, 2, 0], rot[:, 2, 2] = -sin, cos
        pos = np.stack((qn[:, 0], np.zeros(b), qn[:, 1]), -1)
        com = np.einsum("bij,bj->bi", rot, com) + pos
        top = rot @ top[:, :3, :3]
        cos_tilt = tilt_cosine(self._r_up, top)
        px, pz = self._points[:, 0], self._points[:, 2]
        xs = qn[:, :1] + cos[:, None] * px + sin[:, None] * pz
        zs = qn[:, 1:2] - sin[:, None] * px + cos[:, None] * pz
        self._cache = (q, state_version(q), (cos_tilt, com, xs, zs))
        return cos_tilt, com, xs, zs

    # --- task ---------------------------------------------------------------------------------
    def equilibrium(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_up, 0, u_up): upright, the foot flat at rest, u_up = leg_balance's τ_up (the
        contact carries the passive base's load, so no passive torque is needed)."""
        _, _, u_up = self.welded.equilibrium()
        return self.q_up.copy(), np.zeros(self.model.nv), u_up

    def linear_surrogate(self) -> tuple[Robot, list[int]]:
        """leg_balance (:attr:`welded`) on the leg's entries (q_leg, v_leg) of x: while the foot
        sticks flat, the leg moves exactly as the welded leg does (tested), so an LQR designed
        on it is the welded-foot LQR acting through the real contact."""
        nb, n = len(BASE), self.model.nq
        return self.welded, [*range(nb, n), *range(n + nb, 2 * n)]

    def start_box(self) -> tuple[list[float], list[float]]:
        """leg_balance's box on the leg; none on the foot (it starts flat, at rest)."""
        low, high = self.welded.start_box()
        nb, nl = len(BASE), self.welded.model.nv
        pad = lambda x: [0.0] * nb + x[:nl] + [0.0] * nb + x[nl:]  # noqa: E731
        return pad(low), pad(high)

    def initial_state(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Upright with the foot flat at rest, plus ``reinit_offset`` on the leg."""
        x = torch.tensor(self._reinit, dtype=torch.float64)
        return x[: self.model.nq].clone(), x[self.model.nq :].clone()

    def reward(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """leg_balance's r = (1 − w)·r_tilt + w·r_com, the CoM x from the foot's origin."""
        cos_tilt, com, _, _ = self._state_kinematics(q)
        return balance_reward(self.cfg, cos_tilt, com[:, 0] - q.numpy()[:, 0])

    def failure(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """Tilt, CoM (from the foot's origin) or a leg joint limit as leg_balance, or the foot
        tipped (|pitch| ≥ tip_bound) or lifted (its lowest contact ≥ lift_bound up)."""
        cfg, qn, nb = self.cfg, q.numpy(), len(BASE)
        cos_tilt, com, _, zs = self._state_kinematics(q)
        failed = (cos_tilt <= math.cos(cfg.tilt_bound)) | (
            np.abs(com[:, 0] - qn[:, 0]) >= cfg.com_bound
        )
        failed |= limit_failure(self.welded.model, qn[:, nb:], v.numpy()[:, nb:], cfg.limit_margin)
        failed |= (np.abs(qn[:, 2]) >= cfg.tip_bound) | (zs.min(-1) >= cfg.lift_bound)
        return torch.from_numpy(failed)

    # --- sensors ------------------------------------------------------------------------------
    def sensor_names(self) -> list[str]:
        """CoM x, z (m); heel and toe normal forces (N); their centre of pressure x (m); the
        foot's pitch (rad)."""
        return ["com_x", "com_z", "heel_fz", "toe_fz", "cop_x", "foot_pitch"]

    def sensors(self, q: torch.Tensor, v: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
        """The CoM, and the ground's normal forces of one contact step from (q, v) under τ."""
        _, com, xs, _ = self._state_kinematics(q)
        self._probe.step(q, v, tau.numpy(), self.cfg.contact_dt)
        normal = self._probe.last_forces[..., 2]  # [B, n]
        heel, toe = normal[:, self._heel].sum(-1), normal[:, ~self._heel].sum(-1)
        total = heel + toe
        moment = (normal * xs).sum(-1)
        cop = np.divide(moment, total, out=np.zeros_like(total), where=total > 0)
        out = np.stack((com[:, 0], com[:, 2], heel, toe, cop, q.numpy()[:, 2]), axis=-1)
        return torch.from_numpy(out)

    def sensor_failure(self, sensors: torch.Tensor) -> torch.Tensor:
        """The foot unloaded: no normal force under heel or toe (it is in the air)."""
        return ~(sensors[:, 2] + sensors[:, 3] > 0)

    def state_names(self) -> list[str]:
        """q_<name> then v_<name>: foot_x, foot_z, foot_pitch, then leg_balance's (ankle first)."""
        welded = self.welded.state_names()
        nl = len(welded) // 2
        return [f"q_{x}" for x in BASE] + welded[:nl] + [f"v_{x}" for x in BASE] + welded[nl:]

    def action_names(self) -> list[str]:
        """u_<label>: the leg's joint torques, ankle first."""
        return self.welded.action_names()

"""The leg chain standing on a free foot: it can tip about an edge of its sole, slide and lift.

``leg_balance``'s re-rooted Talos leg (:mod:`robots.leg_balance`) with its stance foot
unwelded: the foot is a body on a floating base, ``leg_stand``'s planar one in the sagittal
x-z plane (nq = nv = 6),

    ground ─ foot_x (prismatic x) ─ foot_z (prismatic z) ─ foot_pitch (revolute y) ─ foot
         ─ ankle pitch ─ shank ─ knee ─ thigh ─ hip pitch ─ top

or ``leg_stand_3d``'s free flyer (SE(3): nq = 13 = nv + 1) under the six-joint leg (ankle roll
and pitch, knee, hip pitch, roll and yaw), with the foot's frame the sole's, under the ankle
(q_foot = neutral: flat on the ground, as in leg_balance, with its ``one_leg_posture``: upright
puts the CoM over the sole in x and y). The base is passive; the sole touches the ground z = 0
at its four corners ([heel, toe] × ±width/2), point contacts with Coulomb friction stepped by
:mod:`framework.contact_batch` (velocity level, all robots in one call) or Pinocchio's ADMM
robot by robot (:class:`framework.contact.ContactDynamics`).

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
from framework.contact_batch import BASES, CONTACT_SOLVERS, contact_dynamics, rotations
from framework.errors import ConfigError
from framework.robot import ROBOTS, Robot, state_version
from robots.leg_balance import LegBalance, LegBalanceConfig, balance_reward
from robots.leg_chain import DEFAULT_JOINTS, limit_failure
from robots.leg_kinematics import tilt_cosine

BASE = ("foot_x", "foot_z", "foot_pitch")
"""The planar base's joints (passive), in model order: the foot's pose in the x-z plane."""
FREE_FLYER = ("foot_x", "foot_y", "foot_z", "foot_qx", "foot_qy", "foot_qz", "foot_qw")
"""The free flyer's configuration: the foot's position and unit quaternion."""
FREE_FLYER_V = ("foot_vx", "foot_vy", "foot_vz", "foot_wx", "foot_wy", "foot_wz")
"""The free flyer's velocity (the foot's, in its own frame)."""
SIX_JOINTS = [f"leg_left_{i}_joint" for i in range(1, 7)]
"""Talos's left hip yaw, roll, pitch, knee, ankle pitch and roll, from the hip outward."""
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
    """The sole's tilt from the ground (rad) at which the state fails: it tips about an edge."""
    base: str = "planar_xz"
    """The foot's floating base: ``planar_xz`` (sagittal) or ``free_flyer`` (SE(3))."""
    lift_bound: float = 0.005
    """Height (m) of the sole's lowest contact point above the ground at which the state fails."""


@dataclass
class LegStand3DConfig(LegStandConfig):
    """Balance the six-joint Talos leg upright on a foot that can tip in any direction."""

    name: str = "leg_stand_3d"
    base: str = "free_flyer"
    joints: list[str] = field(default_factory=lambda: list(SIX_JOINTS))
    labels: list[str] | None = field(default_factory=lambda: [
        "hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll"])  # fmt: skip
    actuated_joints: list[str] | None = field(default_factory=lambda: list(SIX_JOINTS))
    """The leg's six joints; the foot's free flyer is passive."""
    hip_roll_joint: str | None = "leg_left_2_joint"
    ankle_roll_joint: str | None = "leg_left_6_joint"
    reinit_offset: list[float] = field(
        default_factory=lambda: [0, 0.011] + [0] * 5 + [0.001] + [0] * 4
    )
    """(δq, δv) from upright, model order (ankle roll, ankle pitch, knee, hip pitch, roll, yaw)."""


@ROBOTS.register("leg_stand")
class LegStand(Robot):
    """Balance upright on a free foot; fails tilted, CoM off the foot, at a joint limit, with
    the foot tipped (the sole's tilt ≥ tip_bound), lifted (lowest corner ≥ lift_bound) or
    unloaded.

    Reward as leg_balance's, with the CoM measured from the foot's origin (under the ankle): its
    x, or on the free flyer its horizontal distance. Sensors, at the start of each period under
    the period's τ: the whole robot's CoM, the normal forces under the heel and the toe (and on
    the free flyer under the left and right edges), their centre of pressure (on flat ground
    the ZMP) and the foot's pitch (and roll). The forces are the period's first contact step
    from that state (``contact_dt``), impulse over time.
    """

    config_class = LegStandConfig
    linearizable = False  # its dynamics are the contact solver's, not the model's ABA
    plant_dynamics = False  # nor may its bodies' inertias differ per robot (no per-robot solver)

    def __init__(self, cfg: LegStandConfig):
        if cfg.base not in BASES:
            raise ConfigError("robot.base", cfg.base, ", ".join(BASES))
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
        self._heel, self._left = self._points[:, 0] < 0, self._points[:, 1] > 0
        self._memo = FirstStep()  # the probe's step is the env stepper's first: solved once
        self._probe = self.make_dynamics(1, max_step=None)
        n, nl = self.model.nq, self.welded.model.nq
        nqb, nvb = self.n_base
        self.q_up = np.concatenate((pin.neutral(self.model)[:nqb], self.welded.q_up))
        leg = self.welded._reinit  # (δq, δv) of the leg, upright included: the foot is at rest
        self._reinit = np.concatenate((self.q_up, np.zeros(self.model.nv)))
        self._reinit[nqb:n], self._reinit[n + nvb :] = leg[:nl], leg[nl:]
        self._r_up = self.welded._r_up
        self._cache: tuple | None = None

    @property
    def planar(self) -> bool:
        """Whether the foot moves in the sagittal plane only (``base = planar_xz``)."""
        return self.cfg.base == "planar_xz"

    @property
    def n_base(self) -> tuple[int, int]:
        """(nq, nv) of the foot's floating base, first in q and v."""
        return (3, 3) if self.planar else (7, 6)

    def build_model(self) -> pin.Model:
        """leg_balance's chain (its model: :attr:`welded`) on the floating base, and the corners."""
        cfg = self.cfg
        shared = {f.name: getattr(cfg, f.name) for f in fields(LegBalanceConfig)}
        shared.update(name="leg_balance", actuated_joints=None)
        self.welded = LegBalance(LegBalanceConfig(**shared))
        """The same leg with the foot welded to the ground (leg_balance)."""
        welded = self.welded.model
        model = pin.Model()
        model.name = welded.name.replace("stance_leg", "standing_leg")
        joint = 0
        if cfg.base == "planar_xz":
            for name, joint_model in zip(BASE, (pin.JointModelPX(), pin.JointModelPZ(),
                                                pin.JointModelRY()), strict=True):  # fmt: skip
                joint = model.addJoint(joint, joint_model, pin.SE3.Identity(), name)
        else:
            joint = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "foot")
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
        model.armature = np.concatenate((np.zeros(model.nv - welded.nv), welded.armature))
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
        """(cos tilt [B], CoM [B, 3], the corners [B, n, 3], the foot's origin [B, 3] and
        rotation [B, 3, 3]) in the world, from leg_balance's batched kinematics moved by the
        foot's pose; cached for the same q."""
        if self._cache is not None and self._cache[0] is q and self._cache[1] == state_version(q):
            return self._cache[2]
        qn = q.numpy()
        nqb = self.n_base[0]
        com, top = self.welded.kinematics.com_and_top(qn[:, nqb:])  # in the foot's frame
        rot = rotations(self.cfg.base, qn[:, :nqb])
        if self.planar:
            pos = np.stack((qn[:, 0], np.zeros(len(qn)), qn[:, 1]), -1)
        else:
            pos = qn[:, :3]
        com = np.einsum("bij,bj->bi", rot, com) + pos
        cos_tilt = tilt_cosine(self._r_up, rot @ top[:, :3, :3])
        corners = np.einsum("bij,nj->bni", rot, self._points) + pos[:, None]
        out = (cos_tilt, com, corners, pos, rot)
        self._cache = (q, state_version(q), out)
        return out

    def _offsets(self, q: torch.Tensor) -> np.ndarray:
        """The CoM's horizontal offset from the foot's origin [B, 2] (x, y)."""
        _, com, _, pos, _ = self._state_kinematics(q)
        return com[:, :2] - pos[:, :2]

    # --- task ---------------------------------------------------------------------------------
    def equilibrium(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_up, 0, u_up): upright, the foot flat at rest, u_up = leg_balance's τ_up (the
        contact carries the passive base's load, so no passive torque is needed)."""
        _, _, u_up = self.welded.equilibrium()
        return self.q_up.copy(), np.zeros(self.model.nv), u_up

    def linear_surrogate(self) -> tuple[Robot, list[int]]:
        """leg_balance (:attr:`welded`) on the leg's entries (q_leg, v_leg) of δx: while the foot
        sticks flat, the leg moves exactly as the welded leg does (tested), so an LQR designed
        on it is the welded-foot LQR acting through the real contact."""
        nvb, nv = self.n_base[1], self.model.nv  # entries of δx = (q ⊖ q_eq, v) [2 nv]
        return self.welded, [*range(nvb, nv), *range(nv + nvb, 2 * nv)]

    def start_box(self) -> tuple[list[float], list[float]]:
        """leg_balance's box on the leg; none on the foot (it starts flat, at rest)."""
        low, high = self.welded.start_box()
        nvb, nl = self.n_base[1], self.welded.model.nv
        pad = lambda x: [0.0] * nvb + x[:nl] + [0.0] * nvb + x[nl:]  # noqa: E731
        return pad(low), pad(high)

    def initial_state(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Upright with the foot flat at rest, plus ``reinit_offset`` on the leg."""
        x = torch.tensor(self._reinit, dtype=torch.float64)
        return x[: self.model.nq].clone(), x[self.model.nq :].clone()

    def reward(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """leg_balance's r = (1 − w)·r_tilt + w·r_com, the CoM from the foot's origin (its x;
        on the free flyer its horizontal distance)."""
        cos_tilt = self._state_kinematics(q)[0]
        off = self._offsets(q)
        return balance_reward(self.cfg, cos_tilt, off[:, 0] if self.planar else np.hypot(*off.T))

    def failure(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """Tilt, CoM (from the foot's origin, x and y) or a leg joint limit as leg_balance, or
        the foot tipped (the sole's tilt ≥ tip_bound) or lifted (lowest contact ≥ lift_bound)."""
        cfg, qn, (nqb, nvb) = self.cfg, q.numpy(), self.n_base
        cos_tilt, _, corners, _, rot = self._state_kinematics(q)
        failed = (cos_tilt <= math.cos(cfg.tilt_bound)) | (
            np.abs(self._offsets(q)).max(-1) >= cfg.com_bound
        )
        failed |= limit_failure(self.welded.model, qn[:, nqb:], v.numpy()[:, nvb:],
                                cfg.limit_margin)  # fmt: skip
        tipped = np.abs(qn[:, 2]) >= cfg.tip_bound if self.planar else (
            rot[:, 2, 2] <= math.cos(cfg.tip_bound))  # fmt: skip
        failed |= tipped | (corners[..., 2].min(-1) >= cfg.lift_bound)
        return torch.from_numpy(failed)

    # --- sensors ------------------------------------------------------------------------------
    def sensor_names(self) -> list[str]:
        """CoM (m); heel and toe (and left and right) normal forces (N); their centre of
        pressure (m); the foot's pitch (and roll) (rad)."""
        if self.planar:
            return ["com_x", "com_z", "heel_fz", "toe_fz", "cop_x", "foot_pitch"]
        return ["com_x", "com_y", "com_z", "heel_fz", "toe_fz", "left_fz", "right_fz", "cop_x",
                "cop_y", "foot_pitch", "foot_roll"]  # fmt: skip

    def sensors(self, q: torch.Tensor, v: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
        """The CoM, and the ground's normal forces of one contact step from (q, v) under τ."""
        _, com, corners, _, rot = self._state_kinematics(q)
        self._probe.step(q, v, tau.numpy(), self.cfg.contact_dt)
        normal = self._probe.last_forces[..., 2]  # [B, n]
        heel, toe = normal[:, self._heel].sum(-1), normal[:, ~self._heel].sum(-1)
        total = heel + toe
        cop = [np.divide((normal * corners[..., i]).sum(-1), total, out=np.zeros_like(total),
                         where=total > 0) for i in (0, 1)]  # fmt: skip
        if self.planar:
            out = (com[:, 0], com[:, 2], heel, toe, cop[0], q.numpy()[:, 2])
        else:
            left, right = normal[:, self._left].sum(-1), normal[:, ~self._left].sum(-1)
            pitch = np.arcsin(np.clip(-rot[:, 2, 0], -1.0, 1.0))
            roll = np.arctan2(rot[:, 2, 1], rot[:, 2, 2])
            out = (*com.T, heel, toe, left, right, *cop, pitch, roll)
        return torch.from_numpy(np.stack(out, axis=-1))

    def sensor_failure(self, sensors: torch.Tensor) -> torch.Tensor:
        """The foot unloaded: no normal force under heel or toe (it is in the air)."""
        i = 2 if self.planar else 3
        return ~(sensors[:, i] + sensors[:, i + 1] > 0)

    def state_names(self) -> list[str]:
        """q_<name> then v_<name>: the foot's base, then leg_balance's (ankle first)."""
        welded = self.welded.state_names()
        nl = len(welded) // 2
        qb, vb = (BASE, BASE) if self.planar else (FREE_FLYER, FREE_FLYER_V)
        return [f"q_{x}" for x in qb] + welded[:nl] + [f"v_{x}" for x in vb] + welded[nl:]

    def action_names(self) -> list[str]:
        """u_<label>: the leg's joint torques, ankle first."""
        return self.welded.action_names()


@ROBOTS.register("leg_stand_3d")
class LegStand3D(LegStand):
    """:class:`LegStand` on a free-flyer foot with the six-joint leg: it can tip forward,
    backward and sideways (:class:`LegStand3DConfig`)."""

    config_class = LegStand3DConfig

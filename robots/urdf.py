"""``robot=urdf``: any URDF or example-robot-data robot, its task described in YAML.

The model (robots/urdf_model.py) comes from ``robot.urdf`` or ``robot.erd``, with its root
(fixed, free-flyer, planar) and locked joints. Its tasks:

- ``hold`` (the default): regulate to ``robot.posture`` and hold it against gravity; the
  equilibrium torque is τ* = RNEA(q*, 0, 0), which the actuators must be able to give.
- ``balance``: the upright equilibrium of a robot with passive joints: the configuration of
  highest centre of mass near the posture (every gravity torque zero there), found by gradient
  ascent on the CoM height and Newton's method on the gravity torques.
- ``reach``: bring ``robot.frame`` to ``robot.target`` (a world position) and hold it there;
  the equilibrium is the inverse kinematics solution nearest the posture, at rest. With
  ``robot.target_box`` each start draws its own target from a box around it, which the
  controller observes (a task command, framework/commands.py) and the LQR's set point follows.

Each task's reward is a weighted sum of bounded terms (``robot.reward``), its failure the joint
limits, a frame's height or tilt and an optional time limit (``robot.failure``), and its starts
the framework's (``starts``) around the equilibrium, in the box ``robot.start_angle`` and
``robot.start_rate``. The equilibrium, the LQR and the basin evaluation follow from it. This
class is the hold task; balance and reach are in robots/urdf_tasks.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
import torch

from framework.configuration import ConfigurationSpace
from framework.errors import ConfigError
from framework.robot import ROBOTS, Robot, RobotConfig, dof_names
from framework.tasks import task
from robots.urdf_model import DEFAULT_POSTURE, geometry, load

HOLD = "hold"


@dataclass
class UrdfRewardConfig:
    """r = alive + Σ_i w_i exp(−e_i²/(2 s_i²)): each term 1 at its goal, falling off over s_i."""

    alive: float = 0.0
    """A constant reward per control step the robot has not failed."""
    posture: float = 1.0
    """w of the posture term, e = ‖q ⊖ q*‖ (rad)."""
    posture_width: float = 0.3
    """s of the posture term (rad)."""
    velocity: float = 0.0
    """w of the velocity term, e = ‖v‖ (rad/s)."""
    velocity_width: float = 2.0
    """s of the velocity term (rad/s)."""
    frame: float = 1.0
    """w of the frame term, e = ‖p_frame − target‖ (m); used by task=reach."""
    frame_width: float = 0.1
    """s of the frame term (m)."""

    def validate(self) -> None:
        """Refuse negative weights and non-positive widths."""
        for name in ("alive", "posture", "velocity", "frame"):
            w = getattr(self, name)
            if not (math.isfinite(w) and w >= 0):
                raise ConfigError(f"robot.reward.{name}", w, "a finite number ≥ 0")
        for name in ("posture_width", "velocity_width", "frame_width"):
            s = getattr(self, name)
            if not (math.isfinite(s) and s > 0):
                raise ConfigError(f"robot.reward.{name}", s, "a finite number > 0")


@dataclass
class UrdfFailureConfig:
    """What ends a robot's episode as a failure, and the time limit that ends it otherwise."""

    joint_limits: bool = True
    """A joint beyond its URDF position limit (less ``limit_margin``) or velocity limit."""
    limit_margin: float = 0.0
    """q within this (rad or m) of a position limit counts as beyond it."""
    frame: str | None = None
    """The frame whose height and tilt are checked; null: no such check."""
    min_height: float | None = None
    """The frame's origin below this height (m, world z) is a failure."""
    max_tilt: float | None = None
    """The frame's z axis tilted more than this from the world's (rad) is a failure."""
    time_limit: float | None = None
    """Each robot starts again this long (s) after its start: a truncation, not a failure."""


@dataclass
class UrdfConfig(RobotConfig):
    """A robot from its URDF and a task from these fields (``pinrl-train --help-fields robot``)."""

    name: str = "urdf"
    task: str = HOLD
    urdf: str | None = None
    """Path of the URDF; set, it is used instead of ``erd``."""
    srdf: str | None = None
    """Path of its SRDF (named postures), with ``urdf``; null: none."""
    package_dirs: list[str] | None = None
    """Folders for the URDF's ``package://`` meshes (animation only); null: its folder and the
    one above it."""
    erd: str | None = "ur5"
    """An example-robot-data robot (its loader's name) when ``urdf`` is null."""
    root: str = "fixed"
    """fixed (the URDF's root welded to the world), free (a free-flyer) or planar."""
    locked_joints: dict[str, float] = field(default_factory=dict)
    """Joints fixed at these values (rad or m), removed from the model."""
    gravity: float | None = None
    """g in m/s² along −z; null: Pinocchio's 9.81."""
    velocity_limit: float | None = None
    """|v| bound (rad/s or m/s) of every joint instead of the URDF's."""
    posture: Any = None
    """The posture q* to hold: a list of nq joint positions, an SRDF posture name, or null:
    the SRDF's ``default`` posture where there is one, else the neutral configuration, or the
    first SRDF posture (by name) strictly inside the limits where the neutral one is not."""
    frame: str | None = None
    """The frame brought to ``target`` (task=reach); null: the model's last frame (its tip)."""
    target: list[float] | None = None
    """The world position [x, y, z] (m) the frame reaches (task=reach); null: 10 cm along
    world x from where the frame is at the posture."""
    target_box: list[float] | None = None
    """Half-widths [dx, dy, dz] (m) of a box around ``target``: each start's target is drawn
    from it and observed after (q, v) (task=reach); null: the one target."""
    start_angle: float = 0.1
    """Half-width of the start box on every joint's position (rad or m) around q*."""
    start_rate: float = 0.5
    """Half-width of the start box on every joint's velocity (rad/s or m/s)."""
    initial_offset: list[float] | None = None
    """The fixed start (δq, δv) [2 nv] from the equilibrium (starts.mode=fixed); null: δq =
    start_angle/2 on every joint, at rest."""
    hold_tolerance: float = 0.05
    """The task is met if its error (rad: the largest joint error; reach: m) averaged over the
    last 5 s is at most this (summary.json's task_met)."""
    reward: UrdfRewardConfig = field(default_factory=UrdfRewardConfig)
    failure: UrdfFailureConfig = field(default_factory=UrdfFailureConfig)


def within_limits(model: pin.Model, q: np.ndarray) -> bool:
    """q lies strictly inside the model's position limits (a joint at its stop is not)."""
    return bool(np.all(q > model.lowerPositionLimit) and np.all(q < model.upperPositionLimit))


def positive(value, name: str, allow_none: bool = False) -> None:
    """Refuse a value that is not a finite number > 0 (or null where ``allow_none``)."""
    if value is None and allow_none:
        return
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ConfigError(f"robot.{name}", value, "a finite number > 0" + ", or null" * allow_none)


@ROBOTS.register("urdf")
class UrdfRobot(Robot):
    """A robot read from a URDF, holding ``robot.posture``: the base of its tasks (hold, and
    balance and reach in robots/urdf_tasks.py, which find another equilibrium)."""

    config_class = UrdfConfig

    def __init__(self, cfg: UrdfConfig):
        cfg.reward.validate()
        for name in ("start_angle", "start_rate", "hold_tolerance"):
            positive(getattr(cfg, name), name)
        positive(cfg.failure.time_limit, "failure.time_limit", allow_none=True)
        super().__init__(cfg)
        self.space = ConfigurationSpace(self.model)
        self.data = self.model.createData()
        self.root_nv = 0 if cfg.root == "fixed" else self.model.joints[1].nv
        self._check_frame()
        self.q_star = self.find_posture()
        self.tau_star = pin.rnea(self.model, self.data, self.q_star, *[np.zeros(self.model.nv)] * 2)
        self.check_held()
        self.episode_seconds = cfg.failure.time_limit
        self.task_tolerance = float(cfg.hold_tolerance)
        n = self.model.nv
        offset = cfg.initial_offset
        if offset is None:  # half the box's δq, towards the middle of each joint's range
            side = np.ones(n)
            if self.model.nq == n:
                low, high = self.model.lowerPositionLimit, self.model.upperPositionLimit
                finite = np.nonzero(np.isfinite(low) & np.isfinite(high))[0]
                side[finite[(low[finite] + high[finite]) / 2 < self.q_star[finite]]] = -1.0
            offset = [*(side * np.asarray(self.start_box()[1][:n]) / 2).tolist(), *[0.0] * n]
        if len(offset) != 2 * n or not all(math.isfinite(x) for x in offset):
            raise ConfigError("robot.initial_offset", list(offset), f"{2 * n} numbers (δq, δv)")
        q0 = self.space.integrate(self.q_star[None], np.asarray(offset[:n], float)[None])[0]
        self._initial = (torch.from_numpy(q0), torch.tensor(offset[n:], dtype=torch.float64))
        if self.failure(*[x[None] for x in self._initial])[0]:
            raise ConfigError("robot.initial_offset", list(offset), "a start that does not fail")

    # --- the model ------------------------------------------------------------------
    def build_model(self) -> pin.Model:
        """The reduced model of robots/urdf_model.py; a free or planar root is not actuated."""
        self.loaded = load(self.cfg)
        model = self.loaded.model
        if self.cfg.actuated_joints is None and self.cfg.root != "fixed":
            self.cfg.actuated_joints = list(model.names)[2:]  # every joint but the root
        return model

    def geometry_models(self) -> tuple[pin.GeometryModel, pin.GeometryModel]:
        """The meshes, locked as the model is (one line if they cannot be found)."""
        return geometry(self.loaded, self.cfg)

    def _check_frame(self) -> None:
        for name in ("frame", "failure.frame"):
            value = self.cfg.frame if name == "frame" else self.cfg.failure.frame
            if value is not None and not self.model.existFrame(value):
                frames = ", ".join(f.name for f in self.model.frames)
                raise ConfigError(f"robot.{name}", value, f"frames of the model: {frames}")

    def find_posture(self) -> np.ndarray:
        """q* of ``robot.posture`` (a list, an SRDF name, or the default), within the limits."""
        cfg, model = self.cfg, self.model
        names = self.loaded.postures
        if cfg.posture is None:
            q = names.get(DEFAULT_POSTURE, pin.neutral(model))
            if DEFAULT_POSTURE not in names and not within_limits(model, q):
                q = next((names[k] for k in sorted(names) if within_limits(model, names[k])), q)
        elif isinstance(cfg.posture, str):
            if cfg.posture not in names:
                allowed = ", ".join(names) or "none (the model has no SRDF postures)"
                raise ConfigError("robot.posture", cfg.posture, f"a list of {model.nq} joint "
                                  f"positions, or an SRDF posture: {allowed}")  # fmt: skip
            q = names[cfg.posture]
        else:
            q = np.asarray(list(cfg.posture), dtype=np.float64)
            if q.shape != (model.nq,) or not np.all(np.isfinite(q)):
                joints = ", ".join(list(model.names)[1:])
                raise ConfigError("robot.posture", list(cfg.posture),
                                  f"{model.nq} finite joint positions ({joints})")  # fmt: skip
        q = pin.normalize(model, np.asarray(q, dtype=np.float64).copy())
        outside = np.nonzero((q < model.lowerPositionLimit) | (q > model.upperPositionLimit))[0]
        if len(outside):
            j = next(j for j in range(1, model.njoints)
                     if model.idx_qs[j] <= outside[0] < model.idx_qs[j] + model.nqs[j])  # fmt: skip
            raise ConfigError("robot.posture", np.round(q, 4).tolist(),
                              f"positions in the joint limits, not {model.names[j]}")  # fmt: skip
        return q

    def passive_dofs(self) -> np.ndarray:
        """Velocity indices no actuator drives (a free or planar root's included)."""
        return np.setdiff1d(np.arange(self.model.nv), self.actuated_dofs)

    def check_held(self) -> None:
        """Refuse an equilibrium the actuators cannot hold: gravity on a passive dof, or a
        holding torque beyond an effort limit."""
        tau, names = self.tau_star, dof_names(self.model)
        passive = self.passive_dofs()
        load = np.abs(tau[passive]) > 1e-6 * max(1.0, float(np.abs(tau).max()))
        if load.any():
            bad = ", ".join(f"{names[i]} ({tau[i]:.3g})" for i in passive[load])
            raise ConfigError("robot.posture", np.round(self.q_star, 4).tolist(),
                              f"an equilibrium of the actuated joints; gravity loads the "
                              f"passive {bad}: actuate them, or robot.task=balance")  # fmt: skip
        over = np.abs(tau[self.actuated_dofs]) > self.effort_bound()
        if over.any():
            bad = ", ".join(names[self.actuated_dofs[over]])
            raise ConfigError(
                "robot.posture",
                np.round(self.q_star, 4).tolist(),
                f"a posture the efforts hold ({bad} need more: robot.effort_limit)",
            )

    # --- the task ---------------------------------------------------------------------
    def initial_state(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The equilibrium displaced by ``robot.initial_offset``."""
        return self._initial[0].clone(), self._initial[1].clone()

    def equilibrium(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q*, 0, u*): the posture held against gravity by u* = S τ*, τ* = RNEA(q*, 0, 0)."""
        return self.q_star.copy(), np.zeros(self.model.nv), self.tau_star[self.actuated_dofs].copy()

    def lqr_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """Bryson's rule: Q = diag(1/h²) of the start box's half-widths h (1 where h = 0),
        R = diag(1/u_max²): each entry's cost is 1 at the box's edge or the effort limit."""
        half = np.asarray(self.start_box()[1], dtype=np.float64)
        half = np.where(half > 0, half, 1.0)
        return np.diag(1.0 / half**2), np.diag(1.0 / self.effort_bound() ** 2)

    def start_box(self) -> tuple[list[float], list[float]]:
        """±start_angle on every joint's δq (at most a quarter of its range: a gripper finger's
        is small), ±start_rate on δv; 0 on a free or planar root."""
        n, r = self.model.nv, self.root_nv
        angle = np.full(n, self.cfg.start_angle)
        if self.model.nq == n:
            span = self.model.upperPositionLimit - self.model.lowerPositionLimit
            angle = np.minimum(angle, np.where(np.isfinite(span), span / 4, np.inf))
        angle[:r] = 0.0
        high = [*angle.tolist(), *[0.0] * r, *[self.cfg.start_rate] * (n - r)]
        return [-h for h in high], high

    def frame_placements(self, q: np.ndarray, name: str) -> list[pin.SE3]:
        """The placement of frame ``name`` at each row of q [B, nq]."""
        model, data, fid = self.model, self.data, self.model.getFrameId(name)
        out = []
        for row in q:
            pin.forwardKinematics(model, data, row)
            out.append(pin.updateFramePlacement(model, data, fid).copy())
        return out

    def task_errors(self, q: torch.Tensor, v: torch.Tensor) -> dict[str, np.ndarray]:
        """e [B] of each reward term with a weight."""
        w, qn = self.cfg.reward, q.numpy()
        out = {}
        if w.posture:
            out["posture"] = np.linalg.norm(self.space.difference(self.q_star[None], qn), axis=1)
        if w.velocity:
            out["velocity"] = np.linalg.norm(v.numpy(), axis=1)
        return out

    def reward(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """r = alive + Σ_i w_i exp(−e_i²/(2 s_i²)) over the weighted terms."""
        return self.weighted(self.task_errors(q, v), len(q))

    def weighted(self, errors: dict[str, np.ndarray], n: int) -> torch.Tensor:
        """r [n] = alive + Σ_i w_i exp(−e_i²/(2 s_i²)) of the terms' errors e_i [n]."""
        w = self.cfg.reward
        r = np.full(n, float(w.alive))
        for term, e in errors.items():
            r += getattr(w, term) * np.exp(-(e**2) / (2 * getattr(w, f"{term}_width") ** 2))
        return torch.from_numpy(r)

    def failure(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """A joint limit exceeded, or the failure frame too low or too tilted."""
        f, qn = self.cfg.failure, q.numpy()
        failed = np.zeros(len(q), dtype=bool)
        if f.joint_limits:
            m, margin = self.model, f.limit_margin
            failed |= ((qn < m.lowerPositionLimit + margin) | (qn > m.upperPositionLimit - margin)
                       ).any(1) | (np.abs(v.numpy()) > m.upperVelocityLimit).any(1)  # fmt: skip
        if f.frame is not None and (f.min_height is not None or f.max_tilt is not None):
            poses = self.frame_placements(qn, f.frame)
            if f.min_height is not None:
                failed |= np.array([m.translation[2] < f.min_height for m in poses])
            if f.max_tilt is not None:
                failed |= np.array([m.rotation[2, 2] < math.cos(f.max_tilt) for m in poses])
        return torch.from_numpy(failed)

    def task_error(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """max_j |q_j ⊖ q*_j| (rad or m): the largest joint error from the posture."""
        d = self.space.difference(self.q_star[None], q.numpy())
        return torch.from_numpy(np.abs(d[:, self.root_nv :]).max(-1))


@task(UrdfRobot, HOLD)
class UrdfHold(UrdfRobot):
    """Hold ``robot.posture`` against gravity (the base class's posture and checks)."""

"""The ``balance`` and ``reach`` tasks of ``robot=urdf`` (robots/urdf.py): where each one's
equilibrium is, found from the posture.

- ``balance``: the upright equilibrium of a robot with passive joints, the configuration of
  highest centre of mass reached from the posture (every gravity torque is zero there).
- ``reach``: the inverse-kinematics posture that puts ``robot.frame`` on ``robot.target``.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pinocchio as pin
import torch

from framework.errors import ConfigError
from framework.tasks import task
from robots.urdf import UrdfRobot

DEFAULT_REACH = np.array([0.1, 0.0, 0.0])
"""task=reach without a target: 10 cm along world x from where the frame is at the posture."""
IK_TOLERANCE = 1e-4
"""A target the inverse kinematics leaves farther than this (m) is out of reach."""
MAX_SET_POINTS = 100_000
"""Targets whose set point is kept (then the table starts afresh)."""


@task(UrdfRobot, "balance")
class UrdfBalance(UrdfRobot):
    """Balance at the upright equilibrium found from the posture (highest CoM, τ* = 0 on the
    passive joints)."""

    def find_posture(self) -> np.ndarray:
        """The configuration of highest CoM reached from the posture, polished by Newton."""
        return upright(self.model, super().find_posture(), self.root_nv)


@task(UrdfRobot, "reach")
class UrdfReach(UrdfRobot):
    """Bring ``robot.frame`` to ``robot.target`` and hold it (the IK posture nearest q*); with
    ``robot.target_box``, to a target drawn at each start (a task command)."""

    def __init__(self, cfg):
        self._set_points: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        super().__init__(cfg)
        self.box = None
        if cfg.target_box is not None:
            self.box = self._check_box(cfg.target_box)

    def find_posture(self) -> np.ndarray:
        """q* = the inverse kinematics solution for the target nearest the posture."""
        cfg, model = self.cfg, self.model
        self.frame = cfg.frame or model.frames[len(model.frames) - 1].name
        self.posture = posture = super().find_posture()
        if cfg.target is None:
            data = model.createData()
            pin.framesForwardKinematics(model, data, posture)
            self.target = data.oMf[model.getFrameId(self.frame)].translation + DEFAULT_REACH
        elif len(cfg.target) != 3 or not all(math.isfinite(x) for x in cfg.target):
            raise ConfigError("robot.target", list(cfg.target), "a world position [x, y, z] (m)")
        else:
            self.target = np.asarray(cfg.target, dtype=np.float64)
        q, miss = inverse_kinematics(model, self.frame, self.target, posture)
        if miss > IK_TOLERANCE:
            raise ConfigError(
                "robot.target",
                list(cfg.target),
                f"a position {cfg.frame} reaches (closest: {miss:.3g} m away)",
            )
        return q

    def _check_box(self, half) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) of the target box; refused unless 3 finite half-widths ≥ 0 whose every
        corner the frame reaches."""
        h = np.asarray(list(half), dtype=np.float64) if len(half) == 3 else None
        if h is None or not (np.all(np.isfinite(h)) and np.all(h >= 0)):
            raise ConfigError("robot.target_box", list(half), "3 half-widths [dx, dy, dz] ≥ 0 (m)")
        for corner in itertools.product(*zip(self.target - h, self.target + h)):
            miss = inverse_kinematics(self.model, self.frame, np.array(corner), self.posture)[1]
            if miss > IK_TOLERANCE:
                raise ConfigError("robot.target_box", list(half), f"a box {self.frame} reaches "
                                  f"(corner {np.round(corner, 4).tolist()} is {miss:.3g} m "
                                  "away)")  # fmt: skip
        return self.target - h, self.target + h

    # --- the target as a command (framework/commands.py) ---------------------------------
    def command_box(self) -> tuple[list[float], list[float]] | None:
        """The target box (world x, y, z, m); None without ``robot.target_box``."""
        return None if self.box is None else (self.box[0].tolist(), self.box[1].tolist())

    def command_names(self) -> list[str]:
        """target_x, target_y, target_z with a target box."""
        return [] if self.box is None else ["target_x", "target_y", "target_z"]

    def set_point(self, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q*, u*) for ``target``: the IK posture from the nominal posture, held by u* = S τ*,
        τ* = RNEA(q*, 0, 0) (each target solved once, then looked up)."""
        key = target.tobytes()
        found = self._set_points.get(key)
        if found is None:
            if len(self._set_points) >= MAX_SET_POINTS:
                self._set_points.clear()
            q = inverse_kinematics(self.model, self.frame, target, self.posture)[0]
            zero = np.zeros(self.model.nv)
            tau = pin.rnea(self.model, self.data, q, zero, zero)
            found = self._set_points[key] = (q, tau[self.actuated_dofs].copy())
        return found

    def set_points(self, command: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(x* [N, nq + nv], u* [N, nu]) for the targets [N, 3]: each at rest at its IK
        posture."""
        rows = [self.set_point(c) for c in np.ascontiguousarray(command.numpy())]
        q = np.stack([r[0] for r in rows])
        x = np.concatenate((q, np.zeros((len(rows), self.model.nv))), -1)
        return torch.from_numpy(x), torch.from_numpy(np.stack([r[1] for r in rows]))

    # --- the task ---------------------------------------------------------------------
    def frame_error(self, q: torch.Tensor, command: torch.Tensor | None = None) -> np.ndarray:
        """‖p_frame − target‖ [B] (m), each row's own target under a command."""
        poses = self.frame_placements(q.numpy(), self.frame)
        target = self.target if command is None else command.numpy()
        return np.linalg.norm(np.stack([m.translation for m in poses]) - target, axis=1)

    def task_errors(self, q: torch.Tensor, v: torch.Tensor,
                    command: torch.Tensor | None = None) -> dict[str, np.ndarray]:  # fmt: skip
        """The base terms (the posture's from each row's IK posture under a command) and the
        frame's distance from the target."""
        out = super().task_errors(q, v)
        if command is not None and self.cfg.reward.posture:
            q_set = self.set_points(command)[0][:, : self.model.nq].numpy()
            out["posture"] = np.linalg.norm(self.space.difference(q_set, q.numpy()), axis=1)
        if self.cfg.reward.frame:
            out["frame"] = self.frame_error(q, command)
        return out

    def reward(self, q: torch.Tensor, v: torch.Tensor,
               command: torch.Tensor | None = None) -> torch.Tensor:  # fmt: skip
        """r = alive + Σ_i w_i exp(−e_i²/(2 s_i²)) over the weighted terms, under each row's
        target."""
        return self.weighted(self.task_errors(q, v, command), len(q))

    def task_error(self, q: torch.Tensor, v: torch.Tensor,
                   command: torch.Tensor | None = None) -> torch.Tensor:  # fmt: skip
        """‖p_frame − target‖ (m)."""
        return torch.from_numpy(self.frame_error(q, command))


def inverse_kinematics(
    model: pin.Model, frame: str, target: np.ndarray, q: np.ndarray, iters: int = 500
) -> tuple[np.ndarray, float]:
    """(q, distance left): damped least squares on the frame's position from q, within the
    joint limits; among solutions it stays near the start (the null space is not moved)."""
    data, fid = model.createData(), model.getFrameId(frame)
    low, high = model.lowerPositionLimit, model.upperPositionLimit
    for _ in range(iters):
        pin.forwardKinematics(model, data, q)
        err = target - pin.updateFramePlacement(model, data, fid).translation
        if np.linalg.norm(err) < 1e-10:
            break
        pin.computeJointJacobians(model, data, q)
        jac = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
        dq = jac.T @ np.linalg.solve(jac @ jac.T + 1e-6 * np.eye(3), err)
        q = np.clip(pin.integrate(model, q, dq), low, high)
    pin.forwardKinematics(model, data, q)
    return q, float(np.linalg.norm(target - pin.updateFramePlacement(model, data, fid).translation))


def upright(model: pin.Model, q: np.ndarray, root_nv: int, iters: int = 2000) -> np.ndarray:
    """The configuration of highest CoM reached from q: gradient ascent on the CoM height from
    q and from q turned by π/2 on each joint in turn (so that a stationary q is left), then
    Newton's method on the gravity torques g(q) = 0 of the non-root joints."""
    data = model.createData()
    free = np.arange(root_nv, model.nv)

    def height(x):
        return pin.centerOfMass(model, data, x)[2]

    def ascend(x):
        for _ in range(iters):
            grad = pin.jacobianCenterOfMass(model, data, x)[2]
            grad[:root_nv] = 0.0
            if np.linalg.norm(grad) < 1e-9:
                break
            step = 1.0
            while step > 1e-8 and height(pin.integrate(model, x, step * grad)) <= height(x):
                step /= 2
            x = pin.integrate(model, x, step * grad)
        return x

    starts = [q]
    for j in free:  # a start off any stationary point: q turned on one joint
        d = np.zeros(model.nv)
        d[j] = math.pi / 2
        starts.append(pin.integrate(model, q, d))
    best = max((ascend(x) for x in starts), key=height)
    for _ in range(50):
        g = pin.computeGeneralizedGravity(model, data, best)[free]
        if np.abs(g).max() < 1e-12:
            break
        dg = pin.computeGeneralizedGravityDerivatives(model, data, best)[np.ix_(free, free)]
        step = np.zeros(model.nv)
        step[free] = -np.linalg.lstsq(dg, g, rcond=None)[0]
        best = pin.integrate(model, best, step)
    return best

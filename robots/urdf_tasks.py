"""The ``balance`` and ``reach`` tasks of ``robot=urdf`` (robots/urdf.py): where each one's
equilibrium is, found from the posture.

- ``balance``: the upright equilibrium of a robot with passive joints, the configuration of
  highest centre of mass reached from the posture (every gravity torque is zero there).
- ``reach``: the inverse-kinematics posture that puts ``robot.frame`` on ``robot.target``.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import torch

from framework.errors import ConfigError
from framework.tasks import task
from robots.urdf import UrdfRobot

DEFAULT_REACH = np.array([0.1, 0.0, 0.0])
"""task=reach without a target: 10 cm along world x from where the frame is at the posture."""


@task(UrdfRobot, "balance")
class UrdfBalance(UrdfRobot):
    """Balance at the upright equilibrium found from the posture (highest CoM, τ* = 0 on the
    passive joints)."""

    def find_posture(self) -> np.ndarray:
        """The configuration of highest CoM reached from the posture, polished by Newton."""
        return upright(self.model, super().find_posture(), self.root_nv)


@task(UrdfRobot, "reach")
class UrdfReach(UrdfRobot):
    """Bring ``robot.frame`` to ``robot.target`` and hold it (the IK posture nearest q*)."""

    def find_posture(self) -> np.ndarray:
        """q* = the inverse kinematics solution for the target nearest the posture."""
        cfg, model = self.cfg, self.model
        self.frame = cfg.frame or model.frames[len(model.frames) - 1].name
        posture = super().find_posture()
        if cfg.target is None:
            data = model.createData()
            pin.framesForwardKinematics(model, data, posture)
            self.target = data.oMf[model.getFrameId(self.frame)].translation + DEFAULT_REACH
        elif len(cfg.target) != 3 or not all(math.isfinite(x) for x in cfg.target):
            raise ConfigError("robot.target", list(cfg.target), "a world position [x, y, z] (m)")
        else:
            self.target = np.asarray(cfg.target, dtype=np.float64)
        q, miss = inverse_kinematics(model, self.frame, self.target, posture)
        if miss > 1e-4:
            raise ConfigError(
                "robot.target",
                list(cfg.target),
                f"a position {cfg.frame} reaches (closest: {miss:.3g} m away)",
            )
        return q

    def frame_error(self, q: torch.Tensor) -> np.ndarray:
        """‖p_frame − target‖ [B] (m)."""
        poses = self.frame_placements(q.numpy(), self.frame)
        return np.linalg.norm(np.stack([m.translation for m in poses]) - self.target, axis=1)

    def task_errors(self, q: torch.Tensor, v: torch.Tensor) -> dict[str, np.ndarray]:
        """The base terms and the frame's distance from the target."""
        out = super().task_errors(q, v)
        if self.cfg.reward.frame:
            out["frame"] = self.frame_error(q)
        return out

    def task_error(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """‖p_frame − target‖ (m)."""
        return torch.from_numpy(self.frame_error(q))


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

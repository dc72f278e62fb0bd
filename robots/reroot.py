"""Re-rooting a leg chain at its stance sole: the ground frame, the reversed joints, the geometry.

The source robot's stance foot is welded to the ground (the universe) and the kinematic tree is
turned around (ground ─ ankle ─ knee ─ hip ─ top); :func:`reroot` builds that model, with "top"
the rest of the robot frozen at the posture (see :mod:`robots.leg_balance`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from framework.errors import ConfigError
from framework.robot import RobotLoadError
from robots.leg_chain import Source

_FLIP = {  # a rotation by π that reverses the joint axis of each aligned revolute type
    "JointModelRX": (pin.JointModelRX, pin.utils.rotate("z", math.pi)),
    "JointModelRY": (pin.JointModelRY, pin.utils.rotate("x", math.pi)),
    "JointModelRZ": (pin.JointModelRZ, pin.utils.rotate("x", math.pi)),
}


@dataclass
class ReRooted:
    """The re-rooted chain and what stays outside it: the foot welded to the ground."""

    model: pin.Model
    foot: pin.Inertia
    """The stance foot's spatial inertia in the world frame (the universe: no algorithm sees it)."""
    ground: pin.SE3
    """The new world frame in the source's world frame at the posture."""
    carrier: dict[int, int]
    """Source joint id → the new joint whose body now carries that source body (0: the ground)."""
    frames: list[pin.SE3]
    """World placement of each new joint at q = 0, universe first (the source at the posture)."""


def reroot(
    src: Source, sole_frame: str | None = None, ankle_height: float | None = None
) -> ReRooted:
    """The :class:`ReRooted` model of ``src``'s kept chain (hip → ankle) standing on its foot."""
    model, q = src.model, src.posture
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    chain = src.joint_ids
    ground = ground_frame(src, data, sole_frame, ankle_height)
    w_m_i = [ground.actInv(data.oMi[j]) for j in range(model.njoints)]

    def inertia(joints) -> pin.Inertia:
        total = pin.Inertia.Zero()
        for j in joints:
            total += w_m_i[j].act(model.inertias[j])
        return total

    subtree = [set(model.subtrees[j]) for j in chain]
    moved = [subtree[k - 1] - subtree[k] for k in range(len(chain) - 1, 0, -1)]
    moved.append(set(range(model.njoints)) - subtree[0])  # the top body: the rest of the robot
    new = pin.Model()
    new.name = f"{src.name}_stance_leg"
    parent, parent_frame = 0, pin.SE3.Identity()
    carrier = dict.fromkeys(subtree[-1], 0)
    frames = [pin.SE3.Identity()]
    for body, j in zip(moved, reversed(chain), strict=True):
        jmodel = model.joints[j]
        kind = jmodel.shortname()
        if kind in _FLIP:
            joint_type, rot = _FLIP[kind]
            new_joint, frame = joint_type(), w_m_i[j] * pin.SE3(rot, np.zeros(3))
        else:  # revolute unaligned: reverse its axis
            new_joint, frame = pin.JointModelRevoluteUnaligned(-jmodel.axis), w_m_i[j]
        iq, iv = jmodel.idx_q, jmodel.idx_v
        parent = new.addJoint(
            parent,
            new_joint,
            parent_frame.actInv(frame),
            model.names[j],
            model.effortLimit[iv : iv + 1].copy(),
            model.upperVelocityLimit[iv : iv + 1].copy(),
            model.lowerPositionLimit[iq : iq + 1] - q[iq],
            model.upperPositionLimit[iq : iq + 1] - q[iq],
        )
        new.appendBodyToJoint(parent, frame.actInv(inertia(body)), pin.SE3.Identity())
        carrier.update(dict.fromkeys(body, parent))
        frames.append(frame)
        parent_frame = frame
    new.lowerVelocityLimit = -new.upperVelocityLimit  # pin 4 sets lower = +upper
    new.armature = np.array([model.armature[model.joints[j].idx_v] for j in reversed(chain)])
    return ReRooted(new, inertia(subtree[-1]), ground, carrier, frames)


def reroot_geometry(src: Source, rerooted: ReRooted, geometry: pin.GeometryModel):
    """``geometry`` of the source moved onto the re-rooted model: each object keeps its place
    at the posture and follows the new joint that carries its body (the foot's: the ground)."""
    data = src.model.createData()
    pin.forwardKinematics(src.model, data, src.posture)
    out = pin.GeometryModel()
    for g in geometry.geometryObjects:
        world = rerooted.ground.actInv(data.oMi[g.parentJoint] * g.placement)
        joint = rerooted.carrier[g.parentJoint]
        moved = g.copy()
        moved.parentJoint, moved.parentFrame = joint, 0
        moved.placement = rerooted.frames[joint].actInv(world)
        out.addGeometryObject(moved)
    return out


def ground_frame(src: Source, data: pin.Data, sole_frame: str | None, ankle_height: float | None):
    """The world frame: on the sole plane under the ankle, the sole's axes (z up)."""
    model, ankle = src.model, src.joint_ids[-1]
    p_ankle = data.oMi[ankle].translation
    if ankle_height is not None:
        if sole_frame is not None or not (math.isfinite(ankle_height) and ankle_height > 0):
            allowed = "a height > 0 in m, and null when robot.sole_frame is set"
            raise ConfigError("robot.ankle_height", ankle_height, allowed)
        return pin.SE3(np.eye(3), p_ankle - np.array([0.0, 0.0, ankle_height]))
    foot = set(model.subtrees[ankle])
    on_foot = [f for f in model.frames if f.parentJoint in foot]
    if sole_frame is None:
        soles = [f.name for f in on_foot if "sole" in f.name.lower()]
        if not soles:
            raise RobotLoadError(
                f"robot.sole_frame=None: {src.name}'s foot has no frame named *sole*; name one of "
                f"{', '.join(f.name for f in on_foot)}, or set robot.ankle_height"
            )
        sole_frame = soles[-1]
    elif sole_frame not in [f.name for f in on_foot]:
        raise RobotLoadError(
            f"robot.sole_frame={sole_frame!r} is not a frame on {src.name}'s foot; its frames: "
            f"{', '.join(f.name for f in on_foot)}"
        )
    sole = data.oMf[model.getFrameId(sole_frame)]
    normal = sole.rotation[:, 2]
    height = float(normal @ (p_ankle - sole.translation))
    return pin.SE3(sole.rotation, p_ankle - height * normal)


def joint_axis(joint: pin.JointModel) -> np.ndarray:
    """The unit axis of a 1-DoF revolute joint in its own frame."""
    kind = joint.shortname()
    if kind == "JointModelRevoluteUnaligned":
        return np.asarray(joint.axis, dtype=np.float64)
    return np.eye(3)["XYZ".index(kind[-1])]

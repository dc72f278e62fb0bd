"""The reduced humanoid leg chain shared by ``leg_swing`` and ``leg_balance`` (no plugin here).

A source humanoid is loaded from example-robot-data by its ``erd.load`` name, without meshes
(``pin.buildModelFromUrdf`` on the loader's URDF: Talos in ~10 ms instead of ~1 s with its
geometry), its velocity limits are fixed (pin 4 gives ``lowerVelocityLimit = +upper``), every
joint but the kept ones is fixed at a posture (the SRDF half-sitting one by default) and the
kept joints, a serial chain listed from the hip outward, are what the plugins actuate.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from framework.errors import ConfigError
from framework.robot import RobotConfig, RobotLoadError
from robots.erd import erd_paths

DEFAULT_JOINTS = ["leg_left_3_joint", "leg_left_4_joint", "leg_left_5_joint"]
"""Talos's left hip pitch, knee and ankle pitch (JointModelRY, effort 160/300/160 N·m)."""
DEFAULT_LABELS = ["hip_pitch", "knee", "ankle_pitch"]
REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")
"""1-DoF revolute joint types (nq = nv = 1) a kept joint may have."""


@dataclass
class LegChainConfig(RobotConfig):
    """Which robot the chain is cut from, which joints it keeps and where the others are fixed."""

    source_robot: str = "talos"
    """example-robot-data robot (``erd.load`` name) the chain is cut from."""
    joints: list[str] = field(default_factory=lambda: list(DEFAULT_JOINTS))
    """Kept joints: a serial chain of 1-DoF revolute joints listed from the hip outward."""
    labels: list[str] | None = field(default_factory=lambda: list(DEFAULT_LABELS))
    """Short names of the kept joints for q_<label>, v_<label>, u_<label>; null: the joint names."""
    reference_posture: str | None = "half_sitting"
    """SRDF reference configuration fixing every other joint; null: the neutral configuration."""
    posture: dict[str, float] = field(default_factory=dict)
    """Angles in rad by source joint name, replacing the reference posture's (1-DoF joints)."""


@dataclass
class Source:
    """The source model (no geometry), its posture and the kept joints' ids in it."""

    name: str
    model: pin.Model
    posture: np.ndarray
    """Full configuration [nq]: the reference posture with the overrides."""
    joint_ids: list[int]
    """Ids of the kept joints in ``model``, hip first."""
    labels: list[str]


def load_model(name: str, field: str = "robot.source_robot") -> pin.Model:
    """The example-robot-data robot ``name`` without geometry; its SRDF postures are loaded.

    Loaders that only read a URDF (and SRDF) are replayed without meshes; loaders that do more
    (reduced variants such as ``talos_legs``, SDF models) go through ``erd.load``.
    """
    import example_robot_data.robots_loader as erd

    files = erd_paths(name, field)
    if files is None:
        model = erd.load(name).model.copy()
    else:
        root = (pin.JointModelFreeFlyer(),) if files.free_flyer else ()
        model = pin.buildModelFromUrdf(files.urdf, *root)
        if files.srdf:
            erd.readParamsFromSrdf(model, files.srdf, False, files.rotor_parameters, None)
    model.lowerVelocityLimit = -model.upperVelocityLimit  # pin 4 sets lower = +upper
    return model


def source_geometry(src: Source) -> tuple[pin.GeometryModel, pin.GeometryModel]:
    """Visual and collision models of the source robot, meshes included (~1 s for Talos)."""
    import example_robot_data as erd

    robot = erd.load(src.name)
    if robot.model.njoints != src.model.njoints:
        raise RobotLoadError(f"robot.source_robot={src.name!r}: its meshes fit another model")
    return robot.visual_model, robot.collision_model


def joint_id(model: pin.Model, name: str, field: str, source: str) -> int:
    """Id of joint ``name``; a one-line error listing the model's joints if there is none."""
    if not model.existJointName(name):
        joints = ", ".join(list(model.names)[1:])
        raise RobotLoadError(f"{field}: {name!r} is not a joint of {source}; its joints: {joints}")
    return model.getJointId(name)


def posture(model: pin.Model, cfg: LegChainConfig) -> np.ndarray:
    """The configuration fixing the other joints: the SRDF reference one with ``cfg.posture``."""
    if cfg.reference_posture is None:
        q = pin.neutral(model)
    else:
        refs = model.referenceConfigurations
        if cfg.reference_posture not in refs:
            have = ", ".join(entry.key() for entry in refs) or "none"
            raise RobotLoadError(
                f"robot.reference_posture={cfg.reference_posture!r}: {cfg.source_robot} has no "
                f"such SRDF posture (it has: {have}); null takes the neutral configuration"
            )
        q = pin.normalize(model, refs[cfg.reference_posture].copy())
    for name, angle in cfg.posture.items():
        j = joint_id(model, name, "robot.posture", cfg.source_robot)
        if model.joints[j].nq != 1:
            raise RobotLoadError(f"robot.posture: {name!r} has nq={model.joints[j].nq}, not 1")
        q[model.joints[j].idx_q] = angle
    return q


def load_source(cfg: LegChainConfig) -> Source:
    """The source robot of ``cfg`` with its checked chain of kept joints and its posture."""
    model = load_model(cfg.source_robot)
    ids = [joint_id(model, n, "robot.joints", cfg.source_robot) for n in cfg.joints]
    if not ids:
        raise RobotLoadError("robot.joints=[]: keep at least one joint")
    for name, j in zip(cfg.joints, ids, strict=True):
        kind = model.joints[j].shortname()
        if kind not in REVOLUTE:
            raise RobotLoadError(
                f"robot.joints: {name!r} of {cfg.source_robot} is a {kind}, not a 1-DoF revolute "
                f"joint ({', '.join(REVOLUTE)})"
            )
    for k in range(1, len(ids)):
        if ids[k - 1] not in model.supports[ids[k]] or ids[k - 1] == ids[k]:
            raise RobotLoadError(
                f"robot.joints: {cfg.joints[k - 1]!r} is not an ancestor of {cfg.joints[k]!r} in "
                f"{cfg.source_robot}: list a serial chain from the hip outward"
            )
    labels = list(cfg.joints) if cfg.labels is None else list(cfg.labels)
    if len(labels) != len(ids):
        raise RobotLoadError(
            f"robot.labels={cfg.labels!r}: one label per kept joint ({len(ids)}), or null"
        )
    return Source(cfg.source_robot, model, posture(model, cfg), ids, labels)


def locked_joints(src: Source) -> list[int]:
    """Ids of every joint but the kept ones (the root included): fixed at the posture."""
    kept = set(src.joint_ids)
    return [j for j in range(1, src.model.njoints) if j not in kept]


def reduced_model(src: Source) -> pin.Model:
    """``pin.buildReducedModel`` locking all joints but the kept ones (root included) at posture."""
    model = pin.buildReducedModel(src.model, locked_joints(src), src.posture)
    # buildReducedModel re-adds the joints, and pin 4's addJoint sets lower = +upper again
    model.lowerVelocityLimit = -model.upperVelocityLimit
    model.name = f"{src.name}_leg_chain"
    return model


def vector(values, n: int, field: str) -> np.ndarray:
    """A config list as a float vector of length n, else a one-line error naming the field."""
    out = np.asarray(values, dtype=np.float64).reshape(-1)
    if out.shape != (n,) or not np.all(np.isfinite(out)):
        raise ConfigError(field, list(values), f"a list of {n} finite numbers")
    return out


def check_state(model: pin.Model, field: str, value, q: np.ndarray, v: np.ndarray, margin: float):
    """Refuse a configured ``value`` whose state (q, v) is already a limit failure."""
    if limit_failure(model, q[None], v[None], margin)[0]:
        low, high = model.lowerPositionLimit + margin, model.upperPositionLimit - margin
        box = ", ".join(f"[{a:.4g}, {b:.4g}]" for a, b in zip(low, high, strict=True))
        vmax = ", ".join(f"{x:.4g}" for x in model.upperVelocityLimit)
        raise ConfigError(field, value, f"q within {box} rad and |v| within {vmax} rad/s")


def rows_any(mask: np.ndarray) -> np.ndarray:
    """``mask.any(-1)`` of a bool [B, n], one column at a time: on a few columns numpy's
    reduction along the last axis costs ~10× these n − 1 element-wise ors."""
    if mask.shape[1] == 0:
        return np.zeros(len(mask), dtype=bool)
    out = mask[:, 0].copy()
    for j in range(1, mask.shape[1]):
        out |= mask[:, j]
    return out


def limit_failure(model: pin.Model, q: np.ndarray, v: np.ndarray, margin: float) -> np.ndarray:
    """Bool [B]: some q outside [lower + margin, upper − margin] or some |v| above its limit."""
    low, high = model.lowerPositionLimit + margin, model.upperPositionLimit - margin
    return rows_any((q < low) | (q > high) | (np.abs(v) > model.upperVelocityLimit))

"""The model of ``robot=urdf``: any URDF or example-robot-data robot, its root and locked joints.

The model is read without meshes (training does not need them): from ``robot.urdf`` (a path,
its SRDF from ``robot.srdf``) or from ``robot.erd`` (an example-robot-data loader's URDF and
SRDF). Its root is the URDF's own (``fixed``), a free-flyer or a planar joint. Joints listed in
``robot.locked_joints`` are fixed at the given values (``pin.buildReducedModel``); the other
joints keep their SRDF reference posture there. Limits the URDF leaves empty (a zero velocity or
effort, lower = upper position limits) are read as "no limit", except the effort, which an
actuated joint needs (``robot.effort_limit``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from framework.errors import ConfigError
from framework.robot import RobotLoadError, load_urdf
from robots.erd import erd_paths

ROOTS = {"fixed": None, "free": pin.JointModelFreeFlyer, "planar": pin.JointModelPlanar}
"""robot.root: the URDF's own root (fixed to the world), a free-flyer or a planar joint."""
DEFAULT_POSTURE = "default"
"""The SRDF posture taken when ``robot.posture`` is null (else the neutral configuration)."""


@dataclass
class LoadedModel:
    """The reduced model, the full one it came from, and what the geometry needs to follow."""

    model: pin.Model
    full: pin.Model
    locked: list[int]
    """Ids in ``full`` of the locked joints."""
    reference: np.ndarray
    """The full configuration the locked joints are fixed at."""
    urdf: str
    package_dirs: list[str]
    postures: dict[str, np.ndarray]
    """The SRDF's named postures, as configurations of the reduced model."""


def read_model(cfg) -> tuple[pin.Model, str, list[str]]:
    """The full model of ``cfg`` (root as asked, SRDF postures read), its URDF and package
    dirs."""
    root = ROOTS[cfg.root]
    if cfg.urdf is not None:
        path = Path(cfg.urdf)
        srdf = cfg.srdf
        dirs = list(cfg.package_dirs or [str(path.parent), str(path.parent.parent)])
        model = load_urdf(path, "robot.urdf", cfg.gravity, root=root, check_meshes=False)
    else:
        files = erd_paths(cfg.erd)
        if files is None:  # a loader that builds its own model (e.g. a reduced variant)
            import example_robot_data as erd

            model = erd.load(cfg.erd).model.copy()
            if (model.joints[1].shortname() == "JointModelFreeFlyer") != (cfg.root == "free"):
                raise ConfigError("robot.root", cfg.root, f"the root {cfg.erd}'s loader builds")
            return model, "", []  # its meshes come from erd.load too (geometry)
        model = load_urdf(files.urdf, "robot.erd", cfg.gravity, root=root, check_meshes=False)
        if files.srdf:
            import example_robot_data.robots_loader as erd

            erd.readParamsFromSrdf(model, files.srdf, False, files.rotor_parameters, None)
        path, srdf, dirs = files.urdf, None, files.package_dirs
    if srdf is not None:
        if not Path(srdf).is_file():
            raise RobotLoadError(f"robot.srdf={str(srdf)!r}: no such SRDF file")
        try:
            pin.loadReferenceConfigurations(model, str(srdf), False)
        except Exception as exc:  # Pinocchio's SRDF parser: its reason on one line
            first = str(exc).strip().splitlines()[0]
            raise RobotLoadError(f"robot.srdf={str(srdf)!r}: cannot be read ({first})") from None
    if model.njoints < 2 or (cfg.root != "fixed" and model.njoints < 3):
        raise RobotLoadError(f"robot.{'urdf' if cfg.urdf else 'erd'}: the model has no joint")
    return model, str(path), dirs


def open_limits(model: pin.Model) -> None:
    """URDF limits left empty read as none: lower ≥ upper position limits, zero velocity
    limits; pin 4's lower velocity limit (= +upper) is set to −upper."""
    low, high = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    empty = low >= high
    low[empty], high[empty] = -np.inf, np.inf
    model.lowerPositionLimit, model.upperPositionLimit = low, high
    vmax = model.upperVelocityLimit.copy()
    vmax[~(vmax > 0)] = np.inf
    model.upperVelocityLimit = vmax
    model.lowerVelocityLimit = -vmax


def joint_ids(model: pin.Model, names, field: str) -> list[int]:
    """Ids of the joints ``names``; one line listing the model's joints for an unknown one."""
    known = list(model.names)[1:]
    for name in names:
        if not model.existJointName(name):
            raise ConfigError(field, name, f"joints of the model: {', '.join(known)}")
    return [model.getJointId(name) for name in names]


def reduce_configuration(full: pin.Model, model: pin.Model, q_full: np.ndarray) -> np.ndarray:
    """The configuration of the reduced ``model`` that ``q_full`` of ``full`` gives its joints."""
    q = pin.neutral(model)
    for j in range(1, model.njoints):
        src = full.joints[full.getJointId(model.names[j])]
        dst = model.joints[j]
        q[dst.idx_q : dst.idx_q + dst.nq] = q_full[src.idx_q : src.idx_q + src.nq]
    return q


def load(cfg) -> LoadedModel:
    """The reduced model of ``cfg``: read, root set, locked joints fixed, limits opened."""
    if cfg.root not in ROOTS:
        raise ConfigError("robot.root", cfg.root, ", ".join(ROOTS))
    if cfg.urdf is None and cfg.erd is None:
        raise ConfigError("robot.urdf", None, "a URDF path, or robot.erd=NAME")
    full, urdf, dirs = read_model(cfg)
    refs = {e.key(): pin.normalize(full, e.data().copy()) for e in full.referenceConfigurations}
    reference = refs.get(DEFAULT_POSTURE, pin.neutral(full))
    locked = joint_ids(full, list(cfg.locked_joints), "robot.locked_joints")
    if cfg.root != "fixed" and 1 in locked:
        raise ConfigError("robot.locked_joints", full.names[1], "joints other than the root")
    for j, (name, value) in zip(locked, cfg.locked_joints.items(), strict=True):
        joint = full.joints[j]
        if joint.nq != 1:
            raise ConfigError("robot.locked_joints", name, "1-DoF joints (a value in rad or m)")
        reference[joint.idx_q] = float(value)
    if len(locked) == full.njoints - 1:
        raise ConfigError("robot.locked_joints", list(cfg.locked_joints), "leave one joint free")
    model = pin.buildReducedModel(full, locked, reference) if locked else full.copy()
    model.name = cfg.erd if cfg.urdf is None else Path(urdf).stem
    open_limits(model)
    if cfg.velocity_limit is not None:
        if not (np.isfinite(cfg.velocity_limit) and cfg.velocity_limit > 0):
            raise ConfigError("robot.velocity_limit", cfg.velocity_limit, "a number > 0, or null")
        model.upperVelocityLimit = np.full(model.nv, float(cfg.velocity_limit))
        model.lowerVelocityLimit = -model.upperVelocityLimit
    postures = {k: reduce_configuration(full, model, q) for k, q in refs.items()}
    return LoadedModel(model, full, locked, reference, urdf, dirs, postures)


def geometry(loaded: LoadedModel, cfg) -> tuple[pin.GeometryModel, pin.GeometryModel]:
    """(visual, collision) of the reduced model, meshes included; one line if they are missing."""
    field = "robot.urdf" if cfg.urdf is not None else "robot.erd"
    try:
        if cfg.urdf is None and not loaded.urdf:
            import example_robot_data as erd

            robot = erd.load(cfg.erd)
            geoms = [robot.visual_model, robot.collision_model]
        else:
            dirs = loaded.package_dirs
            geoms = [pin.buildGeomFromUrdf(loaded.full, loaded.urdf, kind, package_dirs=dirs)
                     for kind in (pin.GeometryType.VISUAL, pin.GeometryType.COLLISION)]  # fmt: skip
    except Exception as exc:  # a mesh Pinocchio cannot find: its reason on one line
        first = str(exc).strip().splitlines()[0]
        raise RobotLoadError(f"{field}: its meshes cannot be loaded for the animation ({first}); "
                             "set robot.package_dirs") from None  # fmt: skip
    if not loaded.locked:
        return geoms[0], geoms[1]
    _, (visual, collision) = pin.buildReducedModel(loaded.full, geoms, loaded.locked,
                                                   loaded.reference)  # fmt: skip
    return visual, collision

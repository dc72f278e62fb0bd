"""example-robot-data's robots by their loader's name: the URDF, SRDF and package folder of
one, for the robots that read their model from files (robot=urdf, the leg chain)."""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from os.path import join

from framework.robot import RobotLoadError


@dataclass
class ErdFiles:
    """The files one example-robot-data loader reads."""

    urdf: str
    srdf: str | None
    package_dirs: list[str]
    """Where ``package://example-robot-data/…`` meshes are found."""
    free_flyer: bool
    """The loader's own root: a free-flyer."""
    rotor_parameters: bool
    """Its SRDF has rotor inertias and gear ratios (``erd.readParamsFromSrdf``)."""


def erd_paths(name: str, field: str = "robot.erd") -> ErdFiles | None:
    """The files of example-robot-data's ``name``; None if its loader does more than read them
    (a reduced variant, an SDF model: it is then loaded through ``erd.load``)."""
    import example_robot_data.robots_loader as erd

    if name not in erd.ROBOTS:
        close = difflib.get_close_matches(name, erd.ROBOTS, n=3, cutoff=0.5)
        examples = close or ["ur5", "panda", "z1", "double_pendulum", "talos_arm"]
        raise RobotLoadError(
            f"{field}={name!r}: not an example-robot-data robot; e.g. {', '.join(examples)} "
            f"({len(erd.ROBOTS)} in all: {', '.join(sorted(erd.ROBOTS))})"
        )
    cls = erd.ROBOTS[name]
    if cls.__init__ is not erd.RobotLoader.__init__ or not cls.urdf_filename or cls.sdf_filename:
        return None
    sub = join(cls.path, cls.urdf_subpath, cls.urdf_filename)
    base = erd.getModelPath(sub)
    srdf = join(base, cls.path, cls.srdf_subpath, cls.srdf_filename) if cls.srdf_filename else None
    dirs = [join(base, "../..")]
    return ErdFiles(join(base, sub), srdf, dirs, bool(cls.free_flyer), cls.has_rotor_parameters)

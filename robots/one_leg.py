"""The one-leg posture: hip and ankle roll that put the whole robot's CoM over the stance sole.

Standing on one leg the CoM must be over the stance foot in y as well as x; Talos's half-sitting
leaves it 8.5 cm to the side (between the feet). :func:`one_leg_posture` solves the roll.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from framework.errors import ConfigError
from robots.leg_balance_config import LegBalanceConfig
from robots.leg_chain import REVOLUTE, Source
from robots.reroot import ground_frame, joint_axis


@dataclass
class OneLeg:
    """The one-leg posture: hip roll θ and ankle roll −sθ with the CoM over the stance sole."""

    posture: np.ndarray
    """The source posture [nq] with the two roll angles set (the ankle pitch left as it was)."""
    joint_ids: tuple[int, int]
    """Source ids of the hip roll and ankle roll joints."""
    angles: tuple[float, float]
    """(hip roll θ, ankle roll −sθ) in rad; s = +1 where the two axes point the same way."""
    ankle_pitch: float
    """The upright ankle-pitch offset (rad) solved with θ: leg_balance's upright q[0]."""
    com: np.ndarray
    """The whole robot's CoM [3] in the ground frame at upright: x and y within 1e-9 m of 0."""


ROLL_AXIS_COS = math.cos(math.radians(30))
"""A roll joint's axis is within 30° of the sole's x at the reference posture."""


def one_leg_posture(src: Source, cfg: LegBalanceConfig, tol: float = 1e-9) -> OneLeg:
    """Roll the stance leg sideways so that the whole robot's CoM is over the sole in y.

    One unknown θ: hip roll = θ, ankle roll = −sθ (s = ±1, the sign of the two roll axes' dot
    product; Talos: both +x, s = 1). With the pitch joints' sum at 0 (half-sitting: −0.411354 +
    0.859395 − 0.448041 = 0) the pelvis-to-sole rotation is Rx(θ)·Ry(0)·Rx(−θ) = I for every θ:
    the torso stays level with the flat sole while the leg leans in the frontal plane. (The
    reference's own rolls, Talos's hip 0 and ankle −0.001708 rad, are replaced: the pelvis rolled
    0.0017 rad on the sole before, 0 now.) ``cfg.posture`` may not set the two roll joints.
    y is solved at upright, not at the posture: the upright search turns the ankle pitch about
    an axis tilted by the ankle roll, which moves the CoM in y too (3.6e-6 m on Talos), so Newton
    runs on both (θ, δ), δ the ankle-pitch offset, for CoM (x, y) = 0 in the ground frame (the
    sole's, :func:`~robots.reroot.ground_frame`, moving with the foot), with the full source
    model's centerOfMass and
    a central-difference Jacobian. Only θ goes into the posture; leg_balance's upright search
    then finds δ again. Talos, half-sitting: θ = −0.1422 rad (−8.15°: the pelvis moves +y, over
    the left foot), δ = 0.00752 rad; CoM (x, y) at upright ~1e-17 m, z 0.8698 m above the sole
    (without: y = −0.08508 m, the feet's midline; x 0 after the upright search).
    """
    model, q0 = src.model, src.posture
    ids = _roll_joints(src, cfg)
    fixed = [n for n in cfg.posture if model.existJointName(n) and model.getJointId(n) in ids]
    if fixed:  # an angle the solve would overwrite: refuse it rather than ignore it
        raise ConfigError(
            "robot.posture",
            cfg.posture,
            f"no angle for {', '.join(fixed)} (robot.one_leg_posture solves it), or "
            f"robot.one_leg_posture=false",
        )
    (iq_h, iq_a) = [model.joints[j].idx_q for j in ids]
    pitch = model.joints[[j for j in src.joint_ids if j not in ids][-1]]  # the kept ankle pitch
    data = model.createData()
    pin.forwardKinematics(model, data, q0)
    axes = [data.oMi[j].rotation @ joint_axis(model.joints[j]) for j in ids]
    sign = 1.0 if axes[0] @ axes[1] > 0 else -1.0

    def com(x: np.ndarray) -> np.ndarray:
        """The whole robot's CoM in the ground frame at (θ, δ): the ground fixed to the foot."""
        q = q0.copy()
        q[iq_h], q[iq_a] = x[0], -sign * x[0]
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        foot_m_ground = data.oMi[src.joint_ids[-1]].actInv(
            ground_frame(src, data, cfg.sole_frame, cfg.ankle_height)
        )
        q[pitch.idx_q] += x[1]  # the ankle pitch turns the robot about the welded foot
        c = pin.centerOfMass(model, data, q)  # forward kinematics at q included
        return (data.oMi[src.joint_ids[-1]] * foot_m_ground).actInv(c)

    x, h = np.array([q0[iq_h], 0.0]), 1e-6
    for _ in range(30):  # Newton on CoM_xy(θ, δ) = 0
        r = com(x)[:2]
        jac = np.column_stack([(com(x + e)[:2] - com(x - e)[:2]) / (2 * h) for e in np.eye(2) * h])
        step = np.linalg.solve(jac, r)
        x -= step
        if np.abs(step).max() < 1e-14:
            break
    c = com(x)
    angles = (float(x[0]), float(-sign * x[0]))
    lows = [model.lowerPositionLimit[i] for i in (iq_h, iq_a)]
    highs = [model.upperPositionLimit[i] for i in (iq_h, iq_a)]
    names = [model.names[j] for j in ids]
    if not (np.abs(c[:2]).max() <= tol and all(map(np.isfinite, angles))) or not all(
        lo <= a <= hi for a, lo, hi in zip(angles, lows, highs, strict=True)
    ):
        need = ", ".join(
            f"{n} = {a:.4g} in [{lo:.4g}, {hi:.4g}]"
            for n, a, lo, hi in zip(names, angles, lows, highs, strict=True)
        )
        raise ConfigError(
            "robot.one_leg_posture",
            cfg.one_leg_posture,
            f"false: no roll within the joint limits puts the CoM over the sole (it needs {need}; "
            f"CoM x, y {c[0]:.3g}, {c[1]:.3g} m)",
        )
    q = q0.copy()
    q[iq_h], q[iq_a] = angles
    return OneLeg(q, ids, angles, float(x[1]), c)


def _roll_joints(src: Source, cfg: LegBalanceConfig) -> tuple[int, int]:
    """Source ids of the hip and ankle roll joints of ``cfg``, checked: each a 1-DoF revolute
    joint, the hip's above the kept hip, the ankle's below the kept ankle (or either one of the
    kept joints: then it is solved at q = 0 of the chain), its axis roll-like."""
    model, hip, ankle = src.model, src.joint_ids[0], src.joint_ids[-1]
    kept = list(src.joint_ids)  # a kept roll joint: the posture is its q = 0
    children = [model.names[c] for c in range(1, model.njoints) if model.parents[c] == ankle]
    data = model.createData()
    pin.forwardKinematics(model, data, src.posture)
    pin.updateFramePlacements(model, data)
    sole_x = ground_frame(src, data, cfg.sole_frame, cfg.ankle_height).rotation[:, 0]
    checks = (  # field, its null default, where the joint must be, in words
        ("hip_roll_joint", model.names[model.parents[hip]] if model.parents[hip] else None,
         list(model.supports[hip])[1:-1] + kept, f"above {model.names[hip]} or kept"),
        ("ankle_roll_joint", children[0] if len(children) == 1 else None,
         list(model.subtrees[ankle])[1:] + kept, f"below {model.names[ankle]} or kept"),
    )  # fmt: skip
    ids = []
    for name, default, allowed, where in checks:
        field_, value = f"robot.{name}", getattr(cfg, name)
        joint = default if value is None else value
        if joint is None or not model.existJointName(joint):
            joints = ", ".join(list(model.names)[1:])
            raise ConfigError(field_, value, f"a joint of {src.name}; its joints: {joints}")
        j = model.getJointId(joint)
        if model.joints[j].shortname() not in REVOLUTE:
            raise ConfigError(field_, joint, f"a 1-DoF revolute joint ({', '.join(REVOLUTE)})")
        if j not in allowed:
            raise ConfigError(field_, joint, f"a joint of the stance leg {where}")
        if abs(data.oMi[j].rotation @ joint_axis(model.joints[j]) @ sole_x) < ROLL_AXIS_COS:
            raise ConfigError(field_, joint, "a roll joint: its axis within 30° of the sole's x")
        ids.append(j)
    return ids[0], ids[1]

"""The one-leg posture of leg_balance and leg_stand: hip and ankle roll put the CoM over the sole.

Every CoM here is the full source model's (``pin.centerOfMass`` on all of Talos), expressed in
the ground frame under the stance ankle, which stays fixed to the foot (as the ground is welded).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import torch

from framework.errors import ConfigError
from framework.robot import ROBOTS, make_robot
from robots.leg_chain import load_source, locked_joints, posture
from robots.one_leg import one_leg_posture

HALF_SITTING_COM_Y = -0.0850771548  # m: Talos's CoM beside the left sole, between the feet


def robot(name: str, **fields):
    return make_robot(ROBOTS.get(name).config_class(**fields))


@pytest.fixture(scope="module")
def balance():
    return robot("leg_balance")


@pytest.fixture(scope="module")
def old():
    return robot("leg_balance", one_leg_posture=False)


def source_com(rob, ankle_pitch: float = 0.0) -> np.ndarray:
    """The whole robot's CoM [3] in the ground frame, the source at its posture with the ankle
    pitch turned by ``ankle_pitch`` about the welded foot (leg_balance's q[0])."""
    src, ankle = rob.source, rob.source.joint_ids[-1]
    model, data = src.model, src.model.createData()
    pin.forwardKinematics(model, data, src.posture)
    foot_m_ground = data.oMi[ankle].actInv(rob.ground)  # the ground is fixed to the foot
    q = src.posture.copy()
    q[model.joints[ankle].idx_q] += ankle_pitch
    com = pin.centerOfMass(model, data, q)
    return (data.oMi[ankle] * foot_m_ground).actInv(com)


def test_the_com_is_over_the_sole_in_x_and_y_at_upright(balance):
    """y is solved with the upright ankle pitch: x and y are both 0 to 1e-9 m at q_up, in the
    full source model and in leg_balance's own kinematics; at the posture itself (ankle pitch not
    yet turned) y is 3.6e-6 m off, the upright turn being about an axis rolled 0.142 rad."""
    com = source_com(balance, balance.q_up[0])
    assert np.abs(com[:2]).max() < 1e-9
    assert com[2] == pytest.approx(0.869810443, abs=1e-8)  # above the sole (0.8766 m before)
    np.testing.assert_allclose(balance._kinematics(balance.q_up[None])[0][0], com, atol=1e-12)
    np.testing.assert_allclose(balance.one_leg.com, com, atol=1e-12)
    assert balance.one_leg.ankle_pitch == pytest.approx(balance.q_up[0], abs=1e-12)
    assert 1e-6 < abs(source_com(balance)[1]) < 1e-5


def test_without_the_option_the_posture_is_the_reference_one(old, balance):
    """one_leg_posture=false is the old leg_balance: the half-sitting posture, the CoM 8.5 cm
    beside the sole; the new one differs from it in the two roll joints only."""
    model, cfg = old.source.model, old.cfg
    np.testing.assert_array_equal(old.source.posture, posture(model, cfg))
    assert old.one_leg is None
    com = source_com(old, old.q_up[0])
    assert com[0] == pytest.approx(0.0, abs=1e-12)  # the upright search, as before
    assert com[1] == pytest.approx(HALF_SITTING_COM_Y, abs=1e-9)
    changed = np.flatnonzero(balance.source.posture != old.source.posture)
    rolls = [model.joints[j].idx_q for j in balance.one_leg.joint_ids]
    assert changed.tolist() == sorted(rolls)


def test_the_rolls_are_opposite_within_their_limits_and_keep_the_torso_level(balance):
    src, one = balance.source, balance.one_leg
    model = src.model
    assert [model.names[j] for j in one.joint_ids] == ["leg_left_2_joint", "leg_left_6_joint"]
    hip, ankle = one.angles
    assert ankle == -hip and hip == pytest.approx(-0.142211, abs=1e-6)  # −8.15°: pelvis to +y
    for j, angle in zip(one.joint_ids, one.angles, strict=True):
        iq = model.joints[j].idx_q
        assert src.posture[iq] == angle
        assert model.lowerPositionLimit[iq] <= angle <= model.upperPositionLimit[iq]
    data = model.createData()
    pin.forwardKinematics(model, data, src.posture)
    pelvis = balance.ground.actInv(data.oMi[1])  # Rx(θ)·Ry(0)·Rx(−θ): level on the sole
    np.testing.assert_allclose(pelvis.rotation, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("name", ["leg_balance", "leg_stand"])
@pytest.mark.parametrize(
    "fields,message",
    [
        (dict(hip_roll_joint="leg_left_9_joint"),
         "robot.hip_roll_joint='leg_left_9_joint' is invalid; allowed: a joint of talos; its "
         "joints: root_joint, leg_left_1_joint, "),
        (dict(ankle_roll_joint="ankle"),
         "robot.ankle_roll_joint='ankle' is invalid; allowed: a joint of talos; its joints: "),
        (dict(hip_roll_joint="leg_right_2_joint"),
         "robot.hip_roll_joint='leg_right_2_joint' is invalid; allowed: a joint of the stance "
         "leg above leg_left_3_joint"),
        (dict(hip_roll_joint="leg_left_1_joint"),
         "robot.hip_roll_joint='leg_left_1_joint' is invalid; allowed: a roll joint"),
        (dict(posture={"leg_left_6_joint": 0.0}),
         "robot.posture={'leg_left_6_joint': 0.0} is invalid; allowed: no angle for "
         "leg_left_6_joint (robot.one_leg_posture solves it)"),
    ],
)  # fmt: skip
def test_bad_roll_joints_are_one_line_errors(name, fields, message):
    with pytest.raises(ConfigError) as err:
        robot(name, **fields)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


def test_no_roll_within_the_limits_is_a_one_line_error():
    cfg = ROBOTS.get("leg_balance").config_class()
    src = load_source(cfg)
    iq = src.model.joints[src.model.getJointId("leg_left_2_joint")].idx_q
    src.model.lowerPositionLimit[iq] = -0.1  # θ = −0.142 rad is needed
    with pytest.raises(ConfigError) as err:
        one_leg_posture(src, cfg)
    message = str(err.value)
    assert message.startswith(
        "robot.one_leg_posture=True is invalid; allowed: false: no roll within the joint limits "
        "puts the CoM over the sole (it needs leg_left_2_joint = -0.1422 in [-0.1, 0.5236], "
    )
    assert "\n" not in message


def test_leg_balance_holds_its_new_equilibrium(balance, old):
    """ABA at (q_up, 0, u_eq) is 0 (as tests/framework/test_linearize.py checks); q_up and u_eq
    moved from the old posture's (the leg leans 0.142 rad sideways, the pitch axes with it)."""
    for rob in (balance, old):
        q, v, u = rob.equilibrium()
        assert np.abs(pin.aba(rob.model, rob.model.createData(), q, v, u)).max() < 1e-9
    q, _, u = balance.equilibrium()
    q_old, _, u_old = old.equilibrium()
    assert q == pytest.approx([0.00752278, 0, 0], abs=1e-8)
    assert q_old == pytest.approx([0.00738006, 0, 0], abs=1e-8)
    assert u == pytest.approx([0.45681333, -115.86401, 4.83509027], rel=1e-6)
    assert u_old == pytest.approx([0.4614712, -117.080802, 4.80975816], rel=1e-6)


def test_leg_stand_stands_on_the_same_posture(balance):
    stand = robot("leg_stand")
    assert stand.welded.one_leg is not None
    np.testing.assert_array_equal(stand.welded.source.posture, balance.source.posture)
    np.testing.assert_array_equal(stand.q_up[3:], balance.q_up)
    q, _, u = stand.equilibrium()
    np.testing.assert_array_equal(u, balance.equilibrium()[2])
    com = stand._state_kinematics(torch.from_numpy(q)[None])[1][0]
    assert np.abs(com[:2]).max() < 1e-9  # over the sole's centre, inside its ±0.065 m width
    old = robot("leg_stand", one_leg_posture=False)
    assert old.welded.one_leg is None
    com = old._state_kinematics(torch.from_numpy(old.q_up)[None])[1][0]
    assert com[1] == pytest.approx(HALF_SITTING_COM_Y, abs=1e-9)  # beyond the sole's edge


def test_leg_swing_keeps_the_reference_posture_and_its_model():
    """leg_swing (the hanging leg) has no one-leg posture: its source posture is half-sitting
    and its model is exactly buildReducedModel of the source at that posture."""
    swing = robot("leg_swing")
    assert not hasattr(swing.cfg, "one_leg_posture")
    src, cfg = swing.source, swing.cfg
    ref = pin.normalize(src.model, src.model.referenceConfigurations["half_sitting"].copy())
    np.testing.assert_array_equal(src.posture, ref)
    np.testing.assert_array_equal(src.posture, posture(src.model, cfg))
    expected = pin.buildReducedModel(src.model, locked_joints(src), ref)
    model = swing.model
    assert model.njoints == expected.njoints == 4
    for j in range(model.njoints):
        assert model.inertias[j] == expected.inertias[j]
        assert model.jointPlacements[j] == expected.jointPlacements[j]
    for name in ("lowerPositionLimit", "upperPositionLimit", "effortLimit", "armature"):
        np.testing.assert_array_equal(getattr(model, name), getattr(expected, name))

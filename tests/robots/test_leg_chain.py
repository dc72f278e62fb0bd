"""The Talos leg chain plugins against the full source model: masses, gravity, re-rooting, ZMP."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import torch

from framework.control.linearize import linearize
from framework.dynamics import Dynamics
from framework.errors import ConfigError
from framework.robot import ROBOTS, RobotLoadError, make_robot
from robots.leg_chain import DEFAULT_JOINTS, load_model
from robots.reroot import joint_axis

G = 9.81
ROMEO = dict(
    source_robot="romeo",
    joints=["LHipPitch", "LKneePitch", "LAnklePitch"],
    labels=None,
    reference_posture=None,
    posture={"LHipPitch": -0.3, "LKneePitch": 0.6, "LAnklePitch": -0.3},
)


def robot(name: str, **fields):
    return make_robot(ROBOTS.get(name).config_class(**fields))


@pytest.fixture(scope="module")
def swing():
    return robot("leg_swing")


@pytest.fixture(scope="module")
def balance():
    return robot("leg_balance")


def _random_chain_q(model: pin.Model, rng, n: int) -> np.ndarray:
    """n joint vectors uniformly inside the model's position limits."""
    return rng.uniform(model.lowerPositionLimit, model.upperPositionLimit, size=(n, model.nq))


def _full_q(rob, q_chain_hip_first: np.ndarray) -> np.ndarray:
    """The source configuration: the posture with the kept joints (hip first) set."""
    src = rob.source
    q = src.posture.copy()
    for j, x in zip(src.joint_ids, q_chain_hip_first, strict=True):
        q[src.model.joints[j].idx_q] = x
    return q


# --- (a) the swing model keeps the source's masses and gravity ---------------------------------
def test_swing_model_keeps_the_source_link_masses(swing):
    src = swing.source
    full, (hip, knee, ankle) = src.model, src.joint_ids
    sub = [set(full.subtrees[j]) for j in (hip, knee, ankle)]
    expected = [
        sum(full.inertias[j].mass for j in s) for s in (sub[0] - sub[1], sub[1] - sub[2], sub[2])
    ]
    masses = [swing.model.inertias[k].mass for k in (1, 2, 3)]
    assert masses == pytest.approx(expected, abs=1e-12)
    assert masses[:2] == pytest.approx([6.82734, 3.63668], abs=1e-12)  # URDF thigh, shank
    foot_links = 1.24433 + 1.59457 + 0.01  # leg_left_5_link, leg_left_6_link, left_sole_link
    assert masses[2] == pytest.approx(foot_links, abs=1e-9)
    assert list(swing.model.names)[1:] == DEFAULT_JOINTS
    assert swing.model.effortLimit.tolist() == [160.0, 300.0, 160.0]
    assert np.array_equal(swing.model.lowerVelocityLimit, -swing.model.upperVelocityLimit)


def test_swing_gravity_torques_equal_the_full_models(swing):
    full, data = swing.source.model, swing.source.model.createData()
    red = swing.model
    idx = [full.joints[j].idx_v for j in swing.source.joint_ids]
    rng = np.random.default_rng(0)
    for q in _random_chain_q(red, rng, 20):
        zero_full, zero = np.zeros(full.nv), np.zeros(red.nv)
        tau_full = pin.rnea(full, data, _full_q(swing, q), zero_full, zero_full)[idx]
        tau = pin.rnea(red, red.createData(), q, zero, zero)
        np.testing.assert_allclose(tau, tau_full, atol=1e-9)


def test_swing_task(swing):
    q_star, v_star, tau_star = swing.equilibrium()
    assert q_star.tolist() == [-0.4, 0.8, -0.4]
    a = pin.aba(swing.model, swing.model.createData(), q_star, v_star, tau_star)
    assert np.abs(a).max() < 1e-9
    q0, v0 = swing.initial_state()
    assert q0.tolist() == [0.0, 0.05, 0.0] and v0.tolist() == [0.0, 0.0, 0.0]
    q = torch.tensor([[*q_star]] * 2 + [[0, -0.01, 0], [0, 0.05, 0]], dtype=torch.float64)
    v = torch.tensor([[0, 0, 0], [2.0, 0, 0], [0, 0, 0], [0, 0, 7.5]], dtype=torch.float64)
    r = swing.reward(q, v)
    assert r[0].item() == 1.0 and r[1].item() == pytest.approx(np.exp(-0.5))  # s_v = 2 rad/s
    d2 = 0.4**2 + 0.81**2 + 0.4**2
    assert r[2].item() == pytest.approx(np.exp(-d2 / (2 * 0.25)))
    assert swing.failure(q, v).tolist() == [False, False, True, True]  # knee < 0; |v| > 5.8
    assert swing.state_names()[:3] == ["q_hip_pitch", "q_knee", "q_ankle_pitch"]


# --- (b) the re-rooted model is the source robot standing on its foot --------------------------
def test_rerooted_mass_and_com_equal_the_full_robots_on_its_foot(balance):
    src, new = balance.source, balance.model
    full, data = src.model, src.model.createData()
    ankle = src.joint_ids[-1]
    total = sum(y.mass for y in full.inertias)
    rerooted = sum(y.mass for y in new.inertias[1:]) + balance.foot.mass
    assert rerooted == pytest.approx(total, abs=1e-9)
    assert total == pytest.approx(90.272192, abs=1e-6)
    pin.forwardKinematics(full, data, src.posture)
    foot_m_ground = data.oMi[ankle].actInv(balance.ground)  # the ground is fixed to the foot
    new_data = new.createData()
    pin.forwardKinematics(new, new_data, np.zeros(3))
    top_m_pelvis = new_data.oMi[3].actInv(balance.ground.actInv(data.oMi[1]))
    q_kept = src.posture[[full.joints[j].idx_q for j in src.joint_ids]]
    rng = np.random.default_rng(1)
    for dq in _random_chain_q(new, rng, 20):  # ankle, knee, hip
        com = pin.centerOfMass(full, data, _full_q(balance, q_kept + dq[::-1]))
        ground = data.oMi[ankle] * foot_m_ground
        expected = ground.actInv(com)
        np.testing.assert_allclose(balance._kinematics(dq[None])[0][0], expected, atol=1e-9)
        moving = pin.centerOfMass(new, new_data, dq) * new_data.mass[0]
        whole = (moving + balance.foot.mass * balance.foot.lever) / total
        np.testing.assert_allclose(whole, expected, atol=1e-9)
        # the pelvis moves with the top body: q_new = q_source − q_posture, no sign flip
        pelvis = ground.actInv(data.oMi[1])
        top = new_data.oMi[3] * top_m_pelvis
        np.testing.assert_allclose(top.homogeneous, pelvis.homogeneous, atol=1e-9)


def test_rerooted_joints_sit_at_the_sources(balance):
    src, new = balance.source, balance.model
    data, new_data = src.model.createData(), new.createData()
    pin.forwardKinematics(src.model, data, src.posture)
    pin.forwardKinematics(new, new_data, np.zeros(3))
    for k, j in enumerate(reversed(src.joint_ids), start=1):
        expected = balance.ground.actInv(data.oMi[j].translation)
        np.testing.assert_allclose(new_data.oMi[k].translation, expected, atol=1e-12)
    ankle = new_data.oMi[1].translation
    assert ankle[:2] == pytest.approx([0, 0], abs=1e-12)
    assert ankle[2] == pytest.approx(0.107, abs=1e-9)  # Talos: left_sole_link 0.107 m below
    q_p = src.posture[[src.model.joints[j].idx_q for j in reversed(src.joint_ids)]]
    np.testing.assert_allclose(new.lowerPositionLimit, [-1.309, 0.0, -2.095] - q_p)
    np.testing.assert_allclose(new.upperVelocityLimit, [5.8, 7.0, 5.8])
    assert new.effortLimit.tolist() == [160.0, 300.0, 160.0]
    assert balance.state_names() == [
        "q_ankle_pitch", "q_knee", "q_hip_pitch", "v_ankle_pitch", "v_knee", "v_hip_pitch",
    ]  # fmt: skip


# --- (c) upright is an unstable equilibrium; (d) ABA and RNEA agree -----------------------------
def test_upright_is_an_unstable_equilibrium(balance):
    q, v, tau = balance.equilibrium()
    model, data = balance.model, balance.model.createData()
    assert q[1:].tolist() == [0.0, 0.0]  # knee and hip at the posture
    assert balance._kinematics(q[None])[0][0, 0] == pytest.approx(0.0, abs=1e-12)  # CoM over ankle
    np.testing.assert_allclose(tau, pin.rnea(model, data, q, v, v), atol=1e-12)
    assert np.abs(pin.aba(model, data, q, v, tau)).max() < 1e-9
    foot = balance.foot
    # it holds the foot's weight only: τ = (r × m g)·a about the ankle's axis a, which the
    # one-leg posture's ankle roll tilts off y (re-rooted, it points along −y)
    pin.forwardKinematics(model, data, q)
    axis = data.oMi[1].rotation @ joint_axis(model.joints[1])
    weight = np.array([0.0, 0.0, -foot.mass * np.linalg.norm(model.gravity.linear)])
    assert tau[0] == pytest.approx(np.cross(foot.lever, weight) @ axis, rel=1e-9)
    assert abs(tau[0]) > 0.4
    lin = linearize(balance, dt=0.01)
    assert lin.eigenvalues().real.max() > 1.0
    assert np.abs(lin.discrete_eigenvalues()).max() > 1.0


@pytest.mark.parametrize("name", ["leg_swing", "leg_balance"])
def test_aba_and_rnea_agree(name, swing, balance):
    rob = swing if name == "leg_swing" else balance
    model, data = rob.model, rob.model.createData()
    rng = np.random.default_rng(2)
    for q in _random_chain_q(model, rng, 20):
        v, tau = rng.normal(size=3), rng.uniform(-100, 100, size=3)
        a = pin.aba(model, data, q, v, tau).copy()
        mass_matrix = pin.crba(model, data, q)
        mass_matrix = np.triu(mass_matrix) + np.triu(mass_matrix, 1).T
        np.testing.assert_allclose(mass_matrix @ a + pin.nle(model, data, q, v), tau, atol=1e-8)
        np.testing.assert_allclose(pin.rnea(model, data, q, v, a), tau, atol=1e-8)


# --- (e) ZMP --------------------------------------------------------------------------------
def _ground_wrench_from_momentum(rob, q, v, tau):
    """(f, n) of the ground on the foot, at the world origin, from the centroidal momentum rate."""
    model, data = rob.model, rob.model.createData()
    a = pin.aba(model, data, q, v, tau).copy()
    pin.computeCentroidalMomentumTimeVariation(model, data, q, v, a)
    mass, com = data.mass[0], data.com[0]
    gravity = model.gravity.linear
    p_dot, l_dot = data.dhg.linear, data.dhg.angular  # moving bodies, about their CoM
    f = p_dot - mass * gravity - rob.foot.mass * gravity
    n = l_dot + np.cross(com, p_dot - mass * gravity)
    n -= np.cross(rob.foot.lever, rob.foot.mass * gravity)
    return f, n


def test_zmp_equals_the_com_when_static_and_matches_the_momentum_rate(balance):
    model, data = balance.model, balance.model.createData()
    rng = np.random.default_rng(3)
    qs = balance.q_up + rng.uniform(-0.2, 0.2, size=(10, 3))
    qs[0] = balance.q_up  # upright: the ZMP under the ankle
    zero = np.zeros((10, 3))
    hold = np.stack([pin.rnea(model, data, q, z, z) for q, z in zip(qs, zero, strict=True)])
    s = balance.sensors(torch.from_numpy(qs), torch.from_numpy(zero), torch.from_numpy(hold))
    np.testing.assert_allclose(s[:, 2], s[:, 0], atol=1e-9)  # ZMP x = CoM x
    assert s[0, 2].item() == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(s[:, 3], balance.kinematics.mass * G, rtol=1e-12)  # f_z = M g
    v, tau = rng.normal(size=(10, 3)), rng.uniform(-50, 50, size=(10, 3))
    s = balance.sensors(torch.from_numpy(qs), torch.from_numpy(v), torch.from_numpy(tau))
    for k in range(10):
        f, n = _ground_wrench_from_momentum(balance, qs[k], v[k], tau[k])
        assert s[k, 2].item() == pytest.approx(-n[1] / f[2], abs=1e-9)
        assert s[k, 3].item() == pytest.approx(f[2], rel=1e-9)


def test_zmp_under_zero_ankle_torque_is_at_the_ankle_up_to_foot_weight_and_shear():
    """τ_ankle = 0: the leg's force passes through the ankle axis (height h); the foot adds its
    weight at x_f: ZMP x = (m_f g x_f − h f_x) / f_z (axes exactly along y: ankle roll 0).

    With armature I_a the joint passes τ − I_a q̈ about its axis: the rotor takes the rest.
    """
    rob = robot("leg_balance", posture={"leg_left_6_joint": 0.0}, one_leg_posture=False)
    rob.model.armature[:] = 0.0
    h = rob.model.jointPlacements[1].translation[2]
    rng = np.random.default_rng(4)
    qs = rob.q_up + rng.uniform(-0.2, 0.2, size=(8, 3))
    v = rng.normal(size=(8, 3))
    tau = np.c_[np.zeros(8), rng.uniform(-150, 0, size=8), rng.uniform(-20, 20, size=8)]
    s = rob.sensors(torch.from_numpy(qs), torch.from_numpy(v), torch.from_numpy(tau))
    foot = rob.foot
    for k in range(8):
        f, _ = _ground_wrench_from_momentum(rob, qs[k], v[k], tau[k])
        expected = (foot.mass * G * foot.lever[0] - h * f[0]) / f[2]
        assert s[k, 2].item() == pytest.approx(expected, abs=1e-9)
    up = torch.from_numpy(rob.equilibrium()[2])[None].clone()
    up[0, 0] = 0.0  # upright, at rest, without the ankle's 0.46 N·m holding the foot's weight
    zmp = rob.sensors(torch.from_numpy(rob.q_up)[None], torch.zeros(1, 3).double(), up)[0, 2]
    assert abs(zmp.item()) < 1e-3  # at the ankle up to the 2.8 kg foot's weight (and shear)


def _sensors_per_member(rob, q, v, tau):
    """The sensors as they were computed before batching (reference): per member, ABA then
    RNEA, data.f[1] (the foot's wrench on joint 1, in joint 1's frame) moved to the world
    origin, plus the foot's weight held; the CoM from Pinocchio's, with the foot's mass."""
    model, data = rob.model, rob.model.createData()
    foot_wrench = rob.foot * (-model.gravity)
    out = np.empty((len(q), 4))
    for b in range(len(q)):
        a = pin.aba(model, data, q[b], v[b], tau[b]).copy()
        pin.rnea(model, data, q[b], v[b], a)
        pin.forwardKinematics(model, data, q[b])
        wrench = data.oMi[1].act(data.f[1]) + foot_wrench  # at the world origin
        com = pin.centerOfMass(model, data, q[b])
        com = (data.mass[0] * com + rob.foot.mass * rob.foot.lever) / rob.kinematics.mass
        fz, ny = wrench.linear[2], wrench.angular[1]
        out[b] = com[0], com[2], -ny / fz, fz
    return out


@pytest.mark.parametrize("batch", [1, 7, 300])
def test_batched_sensors_equal_the_per_member_aba_and_rnea(balance, batch):
    """B = 1 takes the per-member ABA, 7 and 300 the parallel one; all the ground wrench
    of robots/ground_wrench.py (its C where built, else Pinocchio's free-foot RNEA)."""
    model = balance.model
    rng = np.random.default_rng(10 + batch)
    q = _random_chain_q(model, rng, batch)
    v = rng.uniform(-model.upperVelocityLimit, model.upperVelocityLimit, size=(batch, 3))
    tau = rng.uniform(-model.effortLimit, model.effortLimit, size=(batch, 3))
    s = balance.sensors(*(torch.from_numpy(x) for x in (q, v, tau))).numpy()
    # the two sum the same terms in other orders: rounding only (measured ≤ 4e-12 relative)
    np.testing.assert_allclose(s, _sensors_per_member(balance, q, v, tau), rtol=1e-9, atol=0)


@pytest.mark.parametrize("batch", [1, 5, 70])
def test_leg_balance_dynamics_reuse_the_sensors_aba_bit_for_bit(balance, batch, monkeypatch):
    """The env reads the sensors, then steps from the same (q, v, τ): RK4's first ABA is the
    sensors' where both are Pinocchio's parallel ABA (B ≥ 64), else it is recomputed (B = 5:
    the dynamics' per-member ABA, whose LOCAL convention rounds differently)."""
    rng = np.random.default_rng(batch)
    q = torch.from_numpy(balance.q_up + rng.uniform(-0.1, 0.1, size=(batch, 3)))
    v = torch.from_numpy(rng.normal(size=(batch, 3)))
    tau = rng.uniform(-50, 50, size=(batch, 3))
    calls = []
    aba = Dynamics.acceleration
    monkeypatch.setattr(Dynamics, "acceleration", lambda *a: calls.append(1) or aba(*a))
    dynamics, plain = balance.make_dynamics(batch), Dynamics(balance.model, batch)
    expected = plain.step(q, v, tau, 0.01)
    for held in (tau, tau + 1.0):  # the torque the sensors read, another one
        calls.clear()
        balance.sensors(q, v, torch.from_numpy(held))
        got = dynamics.step(q, v, tau, 0.01)
        assert len(calls) == (3 if batch >= 64 and held is tau else 4)
        assert all(torch.equal(x, y) for x, y in zip(got, expected, strict=True))
        assert balance._last_aba is None or batch < 64  # the parallel stepper uses it once


def test_balance_reward_failure_and_sensor_failure(balance):
    q_up = torch.from_numpy(balance.q_up)
    dq = torch.tensor([[0, 0, 0], [0.05, 0, 0], [0.15, 0, 0], [0, 0.4, 0]], dtype=torch.float64)
    q, v = q_up + dq, torch.zeros(4, 3, dtype=torch.float64)
    r = balance.reward(q, v)
    assert r[0].item() == pytest.approx(1.0, abs=1e-12)
    assert ((r >= 0) & (r <= 1)).all()
    # the ankle turns the whole robot: CoM x ≈ −0.75 m · sin δ (Pinocchio's CoM of the bodies
    # above the foot, with the foot's own mass); the knee tilts the top body
    assert balance.failure(q, v).tolist() == [False, False, True, True]
    _, com = balance._state_kinematics(q)
    model, data = balance.model, balance.model.createData()
    moving = pin.centerOfMass(model, data, q[2].numpy())  # the bodies above the welded foot
    total = data.mass[0] + balance.foot.mass
    expected = (data.mass[0] * moving + balance.foot.mass * balance.foot.lever) / total
    np.testing.assert_allclose(com[2], expected, atol=1e-12)
    assert com[2, 0] == pytest.approx(-0.75 * np.sin(0.15), abs=0.02 * np.sin(0.15))
    s = [[0, 0.9, 0.0, 800], [0, 0.9, 0.11, 800], [0, 0.9, -0.1, 800], [0, 0.9, 0, -1]]
    failed = balance.sensor_failure(torch.tensor(s, dtype=torch.float64))
    assert failed.tolist() == [False, True, False, True]  # ZMP past the toe; the foot lifts
    q0, v0 = balance.initial_state()
    assert torch.allclose(q0 - q_up, torch.tensor([0.011, 0, 0], dtype=torch.float64))
    assert v0.tolist() == [0.001, 0.0, 0.0]


# --- (f) another humanoid; (g) errors ----------------------------------------------------------
@pytest.mark.parametrize("name", ["leg_swing", "leg_balance"])
def test_romeo_works_as_source(name):
    rob = robot(name, **ROMEO)
    assert list(rob.model.names)[1:] == (
        ROMEO["joints"] if name == "leg_swing" else ROMEO["joints"][::-1]
    )
    q, v, tau = rob.equilibrium()
    assert np.abs(pin.aba(rob.model, rob.model.createData(), q, v, tau)).max() < 1e-9
    assert rob.state_names()[0] == ("q_LHipPitch" if name == "leg_swing" else "q_LAnklePitch")
    if name == "leg_balance":
        total = sum(y.mass for y in load_model("romeo").inertias)
        assert rob.kinematics.mass == pytest.approx(total, abs=1e-9)
        assert linearize(rob).eigenvalues().real.max() > 1.0


BAD_FIELDS = [
    (
        dict(source_robot="talosx"),
        "robot.source_robot='talosx': not an example-robot-data robot; e.g. talos",
    ),
    (
        dict(joints=["leg_left_9_joint"]),
        "robot.joints: 'leg_left_9_joint' is not a joint of talos; its joints: root_joint, leg_",
    ),
    (
        dict(joints=["root_joint"]),
        "robot.joints: 'root_joint' of talos is a JointModelFreeFlyer, not a 1-DoF revolute",
    ),
    (
        dict(joints=DEFAULT_JOINTS[::-1]),
        "robot.joints: 'leg_left_5_joint' is not an ancestor of 'leg_left_4_joint'",
    ),
    (dict(labels=["a"]), "robot.labels=['a']: one label per kept joint (3), or null"),
    (
        dict(reference_posture="standing"),
        "robot.reference_posture='standing': talos has no such SRDF posture (it has: half_sitting)",
    ),
    (dict(posture={"neck": 0.1}), "robot.posture: 'neck' is not a joint of talos"),
]


@pytest.mark.parametrize("fields,message", BAD_FIELDS)
@pytest.mark.parametrize("name", ["leg_swing", "leg_balance"])
def test_bad_source_or_joint_is_a_one_line_error(name, fields, message):
    with pytest.raises(RobotLoadError) as err:
        robot(name, **fields)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


def test_bad_task_values_are_refused():
    with pytest.raises(ConfigError, match=r"robot.target=\[-0.4, -0.8, -0.4\] is invalid"):
        robot("leg_swing", target=[-0.4, -0.8, -0.4])
    with pytest.raises(ConfigError, match="robot.initial_state=.* a list of 6 finite numbers"):
        robot("leg_swing", initial_state=[0.0, 0.1])
    with pytest.raises(ConfigError, match="robot.support"):
        robot("leg_balance", support=[0.05, 0.1])
    with pytest.raises(RobotLoadError, match="robot.sole_frame='left_gripper'"):
        robot("leg_balance", sole_frame="left_gripper")


def test_meshes_follow_the_reduced_and_rerooted_chains(swing, balance):
    """Each mesh sits where the full robot's does at the same joint angles (pinrl-animate)."""
    import example_robot_data as erd

    full = erd.load("talos")
    fmodel, fvisual = full.model, full.visual_model
    fdata, fgdata = fmodel.createData(), pin.GeometryData(fvisual)
    rng = np.random.default_rng(3)
    ankle = balance.source.joint_ids[-1]
    pin.forwardKinematics(fmodel, fdata, balance.source.posture)
    foot_m_ground = fdata.oMi[ankle].actInv(balance.ground)  # the ground is fixed to the foot
    q_kept = balance.source.posture[[fmodel.joints[j].idx_q for j in balance.source.joint_ids]]
    for rob in (swing, balance):
        visual, _ = rob.geometry_models()
        assert visual.ngeoms == fvisual.ngeoms
        data, gdata = rob.model.createData(), pin.GeometryData(visual)
        for q in _random_chain_q(rob.model, rng, 3):
            pin.updateGeometryPlacements(rob.model, data, visual, gdata, q)
            hip_first = q if rob is swing else q_kept + q[::-1]
            pin.updateGeometryPlacements(fmodel, fdata, fvisual, fgdata, _full_q(rob, hip_first))
            # leg_swing's world is the full robot's; leg_balance's is the ground under the foot
            world = pin.SE3.Identity() if rob is swing else fdata.oMi[ankle] * foot_m_ground
            for g in range(visual.ngeoms):
                expected = world.actInv(fgdata.oMg[g]).homogeneous
                np.testing.assert_allclose(gdata.oMg[g].homogeneous, expected, atol=1e-9)


def test_swing_task_error_and_the_summary_of_who_holds_the_target(swing):
    q = torch.tensor([[-0.3, 0.6, -0.4], [-0.4, 0.8, -0.4]], dtype=torch.float64)
    assert swing.task_error(q, torch.zeros_like(q)).tolist() == pytest.approx([0.2, 0.0])
    from framework.outputs import summarize
    from framework.trainer import train
    from tests.conftest import train_config

    cfg = train_config("robot=leg_swing", "learner=lqr", "~experiment", "sim_time=6",
                       "num_seeds=2", "log.figures=false")  # fmt: skip
    s = summarize(train(cfg), {})
    assert s["task_met"] == [True, True]  # the LQR reaches the target from hanging within 1 s
    assert 0 < s["final_task_error_median"] < s["task_tolerance"]


@pytest.mark.parametrize("columns", [0, 1, 3, 7])
def test_rows_any_is_numpys_any_along_the_last_axis(columns):
    from robots.leg_chain import rows_any

    mask = np.random.default_rng(columns).random((50, columns)) > 0.8
    assert np.array_equal(rows_any(mask), mask.any(-1))
    assert rows_any(mask).dtype == bool and not np.shares_memory(rows_any(mask), mask)

"""leg_stand_3d: the six-joint Talos leg on a free-flyer foot (SE(3)) against the welded leg."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import torch

import robots  # noqa: F401  (registers leg_stand_3d)
from framework.robot import ROBOTS, make_robot
from framework.trainer import train
from tests.conftest import train_config

NQB, NVB = 7, 6  # the free flyer's, first in q and v


def robot(**fields):
    return make_robot(ROBOTS.get("leg_stand_3d").config_class(**fields))


@pytest.fixture(scope="module")
def stand():
    return robot(contact_tolerance=1e-10, contact_iterations=5000)


def on_the_foot(stand, q_leg, v_leg, u):
    """The foot flat at rest at the origin with the leg's (q, v) and τ = (0, u), batched."""
    b = len(q_leg)
    base_q = np.tile(pin.neutral(stand.model)[:NQB], (b, 1))
    q = np.concatenate((base_q, q_leg), 1)
    v = np.concatenate((np.zeros((b, NVB)), v_leg), 1)
    return torch.from_numpy(q), torch.from_numpy(v), np.concatenate((np.zeros((b, NVB)), u), 1)


def test_the_model_is_a_free_flyer_under_six_joints(stand):
    m = stand.model
    assert (m.nq, m.nv) == (13, 12) and m.joints[1].shortname() == "JointModelFreeFlyer"
    assert [j.shortname() for j in stand.welded.model.joints[1:]] == [
        "JointModelRX", "JointModelRY", "JointModelRY", "JointModelRY", "JointModelRX",
        "JointModelRZ"]  # fmt: skip
    assert stand.nu == 6 and stand.sensor_names()[-2:] == ["foot_pitch", "foot_roll"]
    q_up = stand.equilibrium()[0]
    com = stand._state_kinematics(torch.from_numpy(q_up[None]))[1][0]
    assert np.abs(com[:2]).max() < 1e-12  # upright: the CoM over the ankle in x and y


def test_a_sticking_flat_foot_moves_the_leg_as_the_welded_one(stand):
    """The foot flat at rest and loaded at every corner: the free flyer stays still and the
    leg's acceleration is the welded six-joint leg's ABA, both to the solver's tolerance (1e-10
    on the contact velocities: ~1e-9 m/s on the foot, ~1e-7 m/s² on the leg over h = 5 ms)."""
    welded, data = stand.welded.model, stand.welded.model.createData()
    _, _, u_up = stand.equilibrium()
    rng = np.random.default_rng(0)
    b, h = 6, 0.005
    q_leg = stand.welded.q_up + rng.uniform(-0.02, 0.02, (b, 6))
    v_leg = rng.uniform(-0.2, 0.2, (b, 6))
    u = u_up + rng.uniform(-5.0, 5.0, (b, 6))
    q, v, tau = on_the_foot(stand, q_leg, v_leg, u)
    dyn = stand.make_dynamics(b, max_step=None)
    q1, v1 = dyn.step(q, v, tau, h)
    assert (dyn.last_forces[..., 2] > 20).all()  # every corner carries load
    assert dyn.converged.all()
    np.testing.assert_allclose(v1[:, :NVB].numpy(), 0.0, atol=1e-8)
    acc = (v1[:, NVB:].numpy() - v_leg) / h
    aba = np.stack([pin.aba(welded, data, q_leg[i], v_leg[i], u[i]) for i in range(b)])
    np.testing.assert_allclose(acc, aba, rtol=0, atol=1e-6)
    assert np.abs(aba).max() > 1.0


def test_upright_with_the_equilibrium_torques_stays_put_for_1_s():
    stand = robot(contact_tolerance=1e-10)
    q_up, _, u_up = stand.equilibrium()
    q, v, tau = on_the_foot(stand, q_up[None, NQB:], np.zeros((1, 6)), u_up[None])
    dyn = stand.make_dynamics(1)
    for _ in range(100):  # 1 s of 10 ms periods
        q, v = dyn.step(q, v, tau, 0.01)
    assert np.abs(q.numpy() - q_up).max() < 1e-6 and np.abs(v.numpy()).max() < 1e-6
    weight = -stand.model.gravity.linear[2] * sum(y.mass for y in stand.model.inertias)
    assert dyn.last_forces[0, :, 2].sum() == pytest.approx(weight, rel=1e-6)
    assert not stand.failure(q, v)[0]


def leaning(stand, joint: int, axis: int, target: float) -> np.ndarray:
    """The upright leg with joint ``joint`` turned so that the CoM's ``axis`` is at ``target``."""
    q = stand.welded.q_up.copy()
    base = q[joint]

    def com(angle):
        q[joint] = angle
        return stand.welded._kinematics(q[None])[0][0, axis] - target

    lo, hi = base - 0.6, base + 0.6
    assert com(lo) * com(hi) < 0
    for _ in range(60):  # bisection
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if com(mid) * com(lo) > 0 else (lo, mid)
    q[joint] = (lo + hi) / 2
    return q


@pytest.mark.parametrize(
    "name,joint,axis,target,sensor,lifted",
    [
        ("front edge", 1, 0, 0.13, "foot_pitch", slice(0, 2)),  # the ankle pitch; heels up
        ("left edge", 0, 1, 0.09, "foot_roll", [1, 3]),  # the ankle roll; the right corners up
    ],
)
def test_the_foot_tips_about_an_edge_when_the_com_leaves_the_sole(name, joint, axis, target,
                                                                  sensor, lifted):  # fmt: skip
    """The leg held rigid (τ = the welded RNEA) with the CoM beyond the toe (0.1 m) or beyond
    the left edge (0.065 m): the sole turns about that edge, the corners off it lift and unload,
    the edge's stay on the ground, and failure() fires on the tip bound."""
    stand = robot(com_bound=0.5)  # the CoM rule would fire first: test the contact's own rule
    q_leg = leaning(stand, joint, axis, target)
    zero = np.zeros(6)
    u = pin.rnea(stand.welded.model, stand.welded.model.createData(), q_leg, zero, zero)
    q, v, tau = on_the_foot(stand, q_leg[None], zero[None], u[None])
    names = stand.sensor_names()
    assert not stand.failure(q, v)[0]
    dyn = stand.make_dynamics(1)
    angle, up, down, failed = [], [], [], None
    for k in range(100):
        sensors = dict(zip(names, stand.sensors(q, v, torch.from_numpy(tau))[0].tolist()))
        q, v = dyn.step(q, v, tau, 0.01)
        corners = stand._state_kinematics(q)[2][0, :, 2]
        angle.append(abs(sensors[sensor]))
        rest = [i for i in range(4) if i not in np.arange(4)[lifted]]
        up.append(corners[lifted].min())
        down.append(np.abs(corners[rest]).max())
        if stand.failure(q, v)[0]:
            failed = k
            break
    assert failed is not None and failed < 20  # within 0.2 s
    assert np.all(np.diff(angle[1:]) > 0) and up[-1] > 0.002  # turning, those corners up
    assert max(down) < 1e-3  # pivoting on the edge: it stays on the ground
    forces = dyn.last_forces[0, :, 2]
    assert forces[lifted].sum() == 0 and forces[rest].sum() > 0


def test_the_welded_lqr_is_the_reference_and_a_ppo_run_trains():
    """learner=lqr acts through the contact with the welded six-joint leg's gain and holds
    upright for 2 s; PPO trains a 1 s run with finite weights."""
    r = train(train_config("robot=leg_stand_3d", "learner=lqr", "sim_time=2"))
    assert r.failures.tolist() == [0] and r.contact_unconverged.tolist() == [0]
    p = train(train_config("robot=leg_stand_3d", "learner=ppo", "sim_time=1", "num_envs=2",
                           "learner.rollout_steps=16", "learner.minibatch_size=16",
                           "learner.epochs=1"))  # fmt: skip
    assert all(torch.isfinite(w).all() for w in p.learner.parameters()) and p.log.shape[0] == 100

"""The batched contact step (framework/contact_batch.py) against Pinocchio's, robot by robot."""

from __future__ import annotations

from copy import deepcopy

import numpy as np
import pinocchio as pin
import pytest
import torch

import robots.leg_stand  # noqa: F401  (registers leg_stand)
from framework import contact_batch
from framework.contact import ContactDynamics
from framework.contact_batch import BatchedContactDynamics, contact_dynamics, floating_base
from framework.env import PinocchioEnv
from framework.robot import ROBOTS, make_robot
from framework.trainer import train
from tests.conftest import train_config

pytestmark = pytest.mark.skipif(
    contact_batch._contact_admm is None, reason="the batched solver's C extension is not built"
)
H = 0.005  # the default contact step of leg_stand


@pytest.fixture(scope="module")
def stand():
    return make_robot(ROBOTS.get("leg_stand").config_class())


def regimes(stand, b: int = 16, seed: int = 0) -> dict[str, tuple[np.ndarray, ...]]:
    """(q, v, τ) [b, ·] of leg_stand in four contact regimes, from random draws."""
    rng = np.random.default_rng(seed)
    q_up, _, u_up = stand.equilibrium()
    out = {}
    for name in ("sticking", "sliding", "tipping", "lifting"):
        q, v = np.tile(q_up, (b, 1)), np.zeros((b, 6))
        tau = np.zeros((b, 6))
        q[:, 3:] += rng.uniform(-0.03, 0.03, (b, 3))
        v[:, 3:] = rng.uniform(-0.3, 0.3, (b, 3))
        tau[:, 3:] = u_up + rng.uniform(-5.0, 5.0, (b, 3))
        if name == "sliding":  # the foot moving along the ground, fast
            v[:, 0] = rng.choice([-1.0, 1.0], b) * rng.uniform(2.0, 3.0, b)
        elif name == "tipping":  # on its toe or heel edge, rotating further
            side = rng.choice([-1.0, 1.0], b)
            q[:, 2] = side * rng.uniform(0.02, 0.08, b)
            heel, toe = stand.cfg.support
            edge = np.where(side > 0, toe, heel)  # pitch > 0 lifts the heel, the toe stays
            q[:, 1] = edge * np.sin(q[:, 2])  # that edge on the ground
            v[:, 2] = side * rng.uniform(0.5, 2.0, b)
        elif name == "lifting":  # on the ground or above it, leaving it faster than g·h
            q[:, 1] = rng.uniform(0.0, 0.01, b)
            v[:, 1] = rng.uniform(0.2, 0.5, b)
        out[name] = (q, v, tau)
    return out


def test_the_batched_terms_are_pinocchios(stand):
    """v_free, J, M⁻¹Jᵀ and the heights from two abaInParallel calls and the base's pose equal
    the reference's CRBA, RNEA and joint Jacobians robot by robot (to rounding)."""
    states = regimes(stand)
    q, v, tau = (np.concatenate([s[i] for s in states.values()]) for i in range(3))
    frames = stand.cfg.contact_frames
    ref = ContactDynamics(stand.model, frames, len(q), 0.8)
    fast = BatchedContactDynamics(stand.model, frames, len(q), 0.8)
    for a, b in zip(ref.motion(q, v, tau, H), fast.motion(q, v, tau, H), strict=True):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-11)


def free_box() -> tuple[pin.Model, list[str]]:
    """A 3 kg box on a free flyer with a swinging 1 kg arm, four corner frames under it."""
    model = pin.Model()
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    model.appendBodyToJoint(root, pin.Inertia.FromBox(3.0, 0.3, 0.2, 0.1), pin.SE3.Identity())
    arm = model.addJoint(root, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0, 0, 0.05])),
                         "arm")  # fmt: skip
    model.appendBodyToJoint(arm, pin.Inertia.FromCylinder(1.0, 0.02, 0.4),
                            pin.SE3(np.eye(3), np.array([0, 0, 0.2])))  # fmt: skip
    names = []
    for i, (x, y) in enumerate([(-0.15, -0.1), (-0.15, 0.1), (0.15, -0.1), (0.15, 0.1)]):
        names.append(f"corner_{i}")
        placement = pin.SE3(np.eye(3), np.array([x, y, -0.05]))
        model.addFrame(pin.Frame(names[-1], root, placement, pin.FrameType.OP_FRAME))
    return model, names


def test_a_free_flyer_base_has_the_same_terms_and_steps():
    """On SE(3) (nq = nv + 1): the terms and a step of a tilted, spinning box equal the
    reference's, and the floating base is recognised as a free flyer."""
    model, frames = free_box()
    rng = np.random.default_rng(1)
    b = 12
    q = np.stack([pin.randomConfiguration(model, -np.ones(8), np.ones(8)) for _ in range(b)])
    quat = rng.normal(size=(b, 4)) * [0.1, 0.1, 1.0, 1.0]  # tilted a little, any yaw
    q[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    q[:, 2] = 0.06 + rng.uniform(-0.01, 0.005, b)  # some corners down, some up
    v = rng.uniform(-0.5, 0.5, (b, model.nv))
    tau = np.zeros((b, model.nv))
    tau[:, 6] = rng.uniform(-1.0, 1.0, b)
    assert floating_base(model, {1}) == "free_flyer"
    ref = ContactDynamics(model, frames, b, 0.6, tolerance=1e-12, max_iterations=5000)
    fast = BatchedContactDynamics(model, frames, b, 0.6, tolerance=1e-10, max_iterations=2000)
    for a, c in zip(ref.motion(q, v, tau, H), fast.motion(q, v, tau, H), strict=True):
        np.testing.assert_allclose(c, a, rtol=0, atol=1e-11)
    q1, v1, _ = ref.substep(q, v, tau, H)
    q2, v2, lam = fast.substep(q, v, tau, H)
    assert fast.converged.all() and (lam[..., 2] > 0).any() and (lam[..., 2] == 0).any()
    np.testing.assert_allclose(v2, v1, rtol=0, atol=1e-7)
    np.testing.assert_allclose(q2, q1, rtol=0, atol=1e-9)


@pytest.mark.parametrize("regime", ["sticking", "sliding", "tipping", "lifting"])
def test_the_batched_solver_agrees_with_pinocchios_admm(stand, regime):
    """Each regime's step from both solvers: the velocities v' agree to 1e-7 (the batched
    solver and Pinocchio's each at the tolerance 1e-10 on their residuals), as do the contact
    velocities σ = Jv' and the total normal impulse; and the regime is the one meant."""
    q, v, tau = regimes(stand)[regime]
    frames = stand.cfg.contact_frames
    ref = ContactDynamics(stand.model, frames, len(q), 0.8, tolerance=1e-10, max_iterations=5000)
    fast = BatchedContactDynamics(stand.model, frames, len(q), 0.8, tolerance=1e-10,
                                  max_iterations=2000)  # fmt: skip
    _, v1, lam1 = ref.substep(q, v, tau, H)
    _, v2, lam2 = fast.substep(q, v, tau, H)
    assert ref.converged.all() and fast.converged.all()
    np.testing.assert_allclose(v2, v1, rtol=0, atol=1e-7)
    jac = ref.terms(q, v)[2]
    sigma1, sigma2 = np.einsum("bij,bj->bi", jac, v1), np.einsum("bij,bj->bi", jac, v2)
    np.testing.assert_allclose(sigma2, sigma1, rtol=0, atol=1e-7)
    n1, n2 = lam1[..., 2].sum(-1), lam2[..., 2].sum(-1)
    np.testing.assert_allclose(n2, n1, rtol=1e-6, atol=1e-9)
    normal, slip = lam2[..., 2], np.hypot(sigma2[:, 0::3], sigma2[:, 1::3])
    loaded = normal > 1e-6
    if regime == "sticking":  # every corner loaded and still
        assert loaded.all() and slip.max() < 1e-7
    elif regime == "sliding":  # loaded corners slip, on the cone's edge
        assert (slip[loaded] > 0.1).all()
        t = np.hypot(lam2[..., 0], lam2[..., 1])
        np.testing.assert_allclose(t[loaded], 0.8 * normal[loaded], rtol=1e-6)
    elif regime == "tipping":  # one edge carries the robot, the other is unloaded
        heel, toe = normal[:, :2].sum(-1), normal[:, 2:].sum(-1)
        assert ((heel == 0) ^ (toe == 0)).all()
    else:  # in the air or leaving the ground: no force
        assert (normal == 0).all() and (fast.iterations == 0).all()


def test_b_1_and_b_1024_step_the_same_robots_bit_for_bit(stand):
    """Three members of a 1,024-robot env and the same robots alone, over 30 periods under the
    same torques from regime states: the same states and failures, bit for bit, and the same
    rewards to 1e-12 (the leg's batched kinematics round by batch size, ~3e-15)."""
    states = regimes(stand, b=256, seed=3)
    q0, v0, tau0 = (np.concatenate([s[i] for s in states.values()]) for i in range(3))
    rng = np.random.default_rng(4)
    taus = tau0[None] + rng.uniform(-20.0, 20.0, (30, 1024, 6)) * [0, 0, 0, 1, 1, 1]
    big = PinocchioEnv(stand, batch_size=1024)

    def roll(env, rows):
        q, v = torch.from_numpy(q0[rows]), torch.from_numpy(v0[rows])
        out = []
        for tau in taus[:, rows]:
            q, v, r, f = env.transition(q, v, torch.from_numpy(tau[:, 3:]))
            out.append((q.clone(), v.clone(), r.clone(), f.clone()))
        return out

    together = roll(big, slice(None))
    for member in (0, 517, 1023):
        alone = roll(PinocchioEnv(stand, batch_size=1), slice(member, member + 1))
        for (qa, va, ra, fa), (qb, vb, rb, fb) in zip(alone, together, strict=True):
            assert torch.equal(qa[0], qb[member]) and torch.equal(va[0], vb[member])
            assert abs(ra[0] - rb[member]) < 1e-12 and torch.equal(fa[0], fb[member])
    assert any(f.any() for *_, f in together)  # some robots fail: the comparison sees falls


def test_a_solve_short_of_its_tolerance_is_counted_per_member():
    """With 2 iterations the solves stop short: each is counted, per member, in the run's
    result (summary.json's contact_unconverged) and never passed off as converged."""
    r = train(train_config("robot=leg_stand", "learner=lqr", "sim_time=0.2", "num_seeds=2",
                           "robot.contact_iterations=2"))  # fmt: skip
    assert r.contact_unconverged.tolist() == [40, 40]  # 20 periods × 2 steps of 5 ms
    ok = train(train_config("robot=leg_stand", "learner=lqr", "sim_time=0.2"))
    assert ok.contact_unconverged.tolist() == [0]
    assert train(train_config("sim_time=0.2")).contact_unconverged is None  # no contact


def test_a_step_after_the_sensors_probe_is_the_step_without_it(stand):
    """The sensors' probe is the period's first contact step, which the env's stepper then
    looks up instead of solving it again: its result is a lone stepper's, bit for bit."""
    env = PinocchioEnv(stand, batch_size=4)
    q, v = env.starts.initial()
    u = torch.from_numpy(np.tile(stand.equilibrium()[2], (4, 1)))
    q1, v1, _, _ = env.transition(q, v, u)
    alone = contact_dynamics(stand.model, stand.cfg.contact_frames, 4, 0.8,
                             max_step=stand.cfg.contact_dt, tolerance=1e-8,
                             max_iterations=500)  # fmt: skip
    q2, v2 = alone.step(q, v, env.joint_torques(u.numpy()), env.dt)
    assert torch.equal(q1, q2) and torch.equal(v1, v2)


def test_leg_stand_resumes_bit_for_bit():
    """A leg_stand PPO run resumed from its step-100 checkpoint ends as the uninterrupted one."""
    over = ("robot=leg_stand", "learner=ppo", "sim_time=3", "num_envs=2", "learner.epochs=1",
            "learner.rollout_steps=16", "learner.minibatch_size=16")  # fmt: skip
    saved = []
    full = train(train_config(*over, "checkpoint_every=100"),
                 on_checkpoint=lambda c: saved.append(deepcopy(c)))  # fmt: skip
    assert saved[0]["step"] == 100
    resumed = train(train_config(*over, "checkpoint_every=100"), resume=saved[0])
    assert resumed.failure_steps == full.failure_steps
    assert torch.equal(full.log[100:], resumed.log[100:])
    assert torch.equal(full.q, resumed.q) and torch.equal(full.v, resumed.v)
    for (name, a), b in zip(full.learner.state_dict().items(),
                            resumed.learner.state_dict().values()):  # fmt: skip
        if isinstance(a, torch.Tensor):
            assert torch.equal(a, b), name

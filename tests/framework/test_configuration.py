"""nq ≠ nv: q moves by pin.integrate, RK4 keeps fourth order on SO(2) and SE(3), and the
linearisation and the LQR work in the tangent space (continuous joints, a free-flyer)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import example_robot_data as erd
import numpy as np
import pinocchio as pin
import pytest
import torch

from framework.configuration import ConfigurationSpace, is_vector_space
from framework.control.linearize import linearize, state_offset
from framework.control.lqr import lqr_controller
from framework.control.rollout import closed_loop
from framework.dynamics import Dynamics
from framework.env import PinocchioEnv
from framework.robot import Robot, RobotConfig


def free_flyer() -> pin.Model:
    """A free-flying body (asymmetric inertia, off-centre mass) with a swinging arm."""
    m = pin.Model()
    base = m.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    inertia = pin.Inertia(2.0, np.array([0.1, -0.05, 0.02]), np.diag([0.3, 0.2, 0.1]))
    m.appendBodyToJoint(base, inertia, pin.SE3.Identity())
    arm = m.addJoint(base, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0.3, 0, 0])), "arm")
    m.appendBodyToJoint(arm, pin.Inertia.FromBox(0.5, 0.4, 0.05, 0.05),
                        pin.SE3(np.eye(3), np.array([0.2, 0, 0])))  # fmt: skip
    return m


def continuous() -> pin.Model:
    """example-robot-data's double pendulum with continuous joints: q = (cos, sin) per joint."""
    return erd.load("double_pendulum_continuous").model


MODELS = {"free_flyer": free_flyer, "double_pendulum_continuous": continuous}


def start(model: pin.Model, seed: int = 0):
    rng = np.random.default_rng(seed)
    q = pin.integrate(model, pin.neutral(model), 0.5 * rng.standard_normal(model.nv))
    return q, rng.standard_normal(model.nv)


def simulate(model, q0, v0, h, seconds, integrator="rk4"):
    dyn = Dynamics(model, 1)
    q, v = torch.tensor(q0)[None], torch.tensor(v0)[None]
    for _ in range(round(seconds / h)):
        q, v = dyn.step(q, v, np.zeros((1, model.nv)), h, integrator)
    return q[0].numpy(), v[0].numpy()


def test_vector_spaces_are_told_apart_from_manifolds():
    assert is_vector_space(pin.buildSampleModelManipulator())
    assert not is_vector_space(free_flyer()) and not is_vector_space(continuous())


@pytest.mark.parametrize("name", sorted(MODELS))
def test_a_semi_implicit_euler_step_moves_q_by_pin_integrate(name):
    model = MODELS[name]()
    q0, v0 = start(model)
    h = 1e-3
    q1, v1 = simulate(model, q0, v0, h, h, "euler")
    a = pin.aba(model, model.createData(), q0, v0, np.zeros(model.nv))
    np.testing.assert_allclose(v1, v0 + h * a, rtol=0, atol=1e-13)
    np.testing.assert_allclose(q1, pin.integrate(model, q0, h * v1), rtol=0, atol=1e-15)
    assert pin.isNormalized(model, q1)  # quaternion and (cos, sin) stay unit


@pytest.mark.parametrize("name", sorted(MODELS))
def test_rk4_converges_at_fourth_order(name):
    model = MODELS[name]()
    q0, v0 = start(model)
    seconds = 0.2
    ref = simulate(model, q0, v0, seconds / 2048, seconds)
    errors = []
    for n in (16, 32, 64):
        q, v = simulate(model, q0, v0, seconds / n, seconds)
        errors.append(np.linalg.norm(np.concatenate((pin.difference(model, ref[0], q),
                                                     v - ref[1]))))  # fmt: skip
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert min(orders) > 3.7, (errors, orders)


def test_the_manifold_rk4_is_the_additive_one_on_a_vector_space():
    model = pin.buildSampleModelManipulator()
    dyn = Dynamics(model, 2)
    rng = np.random.default_rng(3)
    q, v = rng.standard_normal((2, model.nq)), rng.standard_normal((2, model.nv))
    tau = rng.standard_normal((2, model.nv))
    for a, b in zip(dyn._rk4(q, v, tau, 0.01), dyn._rk4_manifold(q, v, tau, 0.01)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-14)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_the_linearisation_is_taken_in_the_tangent_space(name):
    model = MODELS[name]()
    q_eq, v_eq = start(model, seed=1)
    tau = np.random.default_rng(2).standard_normal(model.nv)
    lin = linearize(model, q_eq, v_eq, tau)
    nv = model.nv
    assert lin.A.shape == (2 * nv, 2 * nv) and lin.B.shape == (2 * nv, nv)
    data, eps = model.createData(), 1e-6
    for i in range(nv):  # ∂ABA/∂q along q_eq ⊕ ε e_i, by central differences
        e = np.zeros(nv)
        e[i] = eps
        up = pin.aba(model, data, pin.integrate(model, q_eq, e), v_eq, tau).copy()
        down = pin.aba(model, data, pin.integrate(model, q_eq, -e), v_eq, tau).copy()
        np.testing.assert_allclose(lin.A[nv:, i], (up - down) / (2 * eps), atol=1e-5)
    space = ConfigurationSpace(model)
    x = np.concatenate((pin.integrate(model, q_eq, np.full(nv, 0.01)), v_eq + 0.02))
    dx = state_offset(space, x, lin.x_eq).numpy()
    np.testing.assert_allclose(dx, np.concatenate((np.full(nv, 0.01), np.full(nv, 0.02))))


@dataclass
class UprightConfig(RobotConfig):
    """The continuous double pendulum held upright (a robot defined in this test only)."""

    name: str = "double_pendulum_continuous"
    effort_limit: float | None = 5.0


class Upright(Robot):
    """example-robot-data's continuous double pendulum; fails when a link tilts 0.5 rad."""

    config_class = UprightConfig

    def build_model(self):
        return continuous()

    def equilibrium(self):
        return pin.neutral(self.model), np.zeros(2), np.zeros(2)

    def initial_state(self):
        return torch.from_numpy(pin.neutral(self.model)), torch.zeros(2, dtype=torch.float64)

    def reward(self, q, v):
        return torch.ones(len(q), dtype=torch.float64)

    def failure(self, q, v):
        angles = torch.atan2(q[:, 1::2], q[:, 0::2])
        return (angles.abs() > 0.5).any(-1)


def test_the_lqr_balances_a_robot_with_continuous_joints():
    robot = Upright(UprightConfig())
    env = PinocchioEnv(robot, batch_size=6, dt=0.01)
    law = lqr_controller(robot, env.dt)
    assert law is not None
    rng = np.random.default_rng(4)
    space = ConfigurationSpace(robot.model)
    dq = 0.05 * rng.standard_normal((6, 2))
    q0 = torch.from_numpy(space.integrate(np.tile(pin.neutral(robot.model), (6, 1)), dq))
    v0 = torch.from_numpy(0.1 * rng.standard_normal((6, 2)))
    rollout = closed_loop(env, law, q0, v0, steps=500)
    assert (rollout.first_failure < 0).all()  # held for 5 s


@dataclass
class FloatingConfig(RobotConfig):
    """A free-flying body with one motor, on its arm (a robot defined in this test only)."""

    name: str = "floating"
    actuated_joints: list[str] | None = None


class Floating(Robot):
    """The free-flyer model above; only ``arm`` is actuated."""

    config_class = FloatingConfig

    def build_model(self):
        model = free_flyer()
        model.effortLimit[6] = 10.0
        return model


def test_a_free_flyer_is_refused_a_linearisation_about_a_state_it_cannot_hold():
    """In the air, gravity pulls the base: holding it would need torque on the passive base."""
    robot = Floating(FloatingConfig(actuated_joints=["arm"]))
    assert robot.nu == 1 and robot.actuated_dofs.tolist() == [6]
    with pytest.raises(ValueError) as exc:
        linearize(robot)
    assert str(exc.value).startswith("the equilibrium needs torque on the passive joint(s) base_")
    assert "allowed: a state the actuated joints alone can hold" in str(exc.value)
    assert lqr_controller(robot, 0.01) is None  # no reference LQR, rather than a wrong one


def test_lqr_weights_count_the_tangent_states_not_the_coordinates():
    """q_weights has 2·nv entries (δq, v): 4 on the continuous double pendulum, whose
    observation has nq + nv = 6; 6 weights are refused in one line naming the field."""
    from framework.errors import ConfigError
    from tests.learners.test_lqr import make_lqr

    env = PinocchioEnv(Upright(UprightConfig()), batch_size=1, dt=0.01)
    assert env.obs_dim == 6
    heavy = make_lqr(env, q_weights=[100.0, 100.0, 1.0, 1.0]).gain
    assert heavy.shape == (2, 4) and heavy.abs().sum() > make_lqr(env).gain.abs().sum()
    with pytest.raises(ConfigError, match=r"learner\.q_weights=.*a list of 4 numbers ≥ 0"):
        make_lqr(env, q_weights=[1.0] * 6)


def test_a_residual_on_a_manifold_robot_is_refused_export_in_one_line():
    """The exported residual would need q ⊖ q_eq (pin.difference) in C: refused, naming the
    field, rather than exported with a wrong δx = q − q_eq."""
    from framework.errors import ConfigError
    from learners.mlp import BatchedMLP
    from learners.mlp_policy import member_policy
    from learners.residual import LQROffset

    robot = Upright(UprightConfig())
    prior = LQROffset(robot, 0.01)
    net = BatchedMLP([0], [6, 8, 2])
    ones = torch.ones(6, dtype=torch.float64)
    with pytest.raises(ConfigError, match=r"learner\.action_offset='lqr' is invalid; allowed: "
                       "none or equilibrium to export"):  # fmt: skip
        member_policy(net, 0, 2, 0 * ones, ones, torch.zeros(2), 5.0, 5.0, prior=prior)

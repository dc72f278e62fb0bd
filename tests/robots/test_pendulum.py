"""The pendulum plugin against the paper's equation m l² ẍ = m g l sin x + u."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import torch

from framework.robot import ROBOTS, make_robot


def pendulum():
    return make_robot(ROBOTS.get("pendulum").config_class())


def test_aba_equals_analytic_dynamics_on_random_states():
    robot = pendulum()
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(1)
    m = length = 1.0
    g = 9.81
    for _ in range(200):
        x, xdot, u = rng.uniform(-math.pi, math.pi), rng.uniform(-5, 5), rng.uniform(-5, 5)
        a = pin.aba(model, data, np.array([x]), np.array([xdot]), np.array([u]))[0]
        assert abs(a - (m * g * length * math.sin(x) + u) / (m * length**2)) < 1e-9


def test_model_is_the_papers_unit_pendulum():
    robot = pendulum()
    assert robot.model.nq == robot.model.nv == 1
    assert abs(sum(i.mass for i in robot.model.inertias) - 1.0) < 1e-12
    assert robot.model.effortLimit[0] == 5.0


def test_reward_and_failure_are_the_papers():
    robot = pendulum()
    q = torch.tensor([[0.0], [0.15], [-0.3], [0.31]], dtype=torch.float64)
    v = torch.zeros_like(q)
    r = robot.reward(q, v)
    assert torch.allclose(r[0], torch.tensor(1.0, dtype=torch.float64))
    expected = (math.cos(0.15) - math.cos(0.3)) / (1 - math.cos(0.3))
    assert abs(r[1].item() - expected) < 1e-15
    assert abs(r[2].item()) < 1e-15
    assert robot.failure(q, v).tolist() == [False, False, True, True]


def test_reward_is_torchs_arithmetic_bit_for_bit():
    # torch's cos (numpy's rounds differently), then the affine map: the same two roundings
    robot, cos_f = pendulum(), math.cos(0.3)
    g = torch.Generator().manual_seed(5)
    for b in (1, 7, 1024, 4099):
        q = 0.4 * torch.randn(b, 1, generator=g, dtype=torch.float64)
        expected = (torch.cos(q[:, 0]) - cos_f) / (1.0 - cos_f)
        assert torch.equal(robot.reward(q, torch.zeros_like(q)), expected)


def test_initial_and_reinit_state():
    q0, v0 = pendulum().reinit_state()
    assert q0.tolist() == [0.011] and v0.tolist() == [0.001]

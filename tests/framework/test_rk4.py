"""RK4's stage arithmetic in C (framework/_rk4.c): numpy's bits, on every robot it steps."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from framework import dynamics
from framework.config import compose_train_config
from framework.trainer import build

rk4 = pytest.importorskip("framework._rk4", reason="built where pip had a C compiler")


def trajectory(robot: str, batch: int, steps: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """(q, v) of every step under a random torque of ±30 % of the limits (failed robots
    re-initialised), from the env's own transition."""
    extra = [] if robot == "pendulum" else [f"robot={robot}", "learner=ppo"]
    cfg = compose_train_config([f"num_seeds={batch}", "log.progress=false", *extra])
    env, _ = build(cfg)
    g = torch.Generator().manual_seed(1)
    q, v, qs, vs = env.q_init.clone(), env.v_init.clone(), [], []
    for _ in range(steps):
        u = (torch.rand(batch, env.nu, generator=g, dtype=torch.float64) - 0.5) * 0.6 * env.tau_max
        q, v, _, failed = env.transition(q, v, u)
        qs.append(q.numpy().copy()), vs.append(v.numpy().copy())
        q, v = env.reinit(q, v, failed)
    return np.stack(qs), np.stack(vs)


@pytest.mark.parametrize(("robot", "batch"), [
    ("pendulum", 1), ("pendulum", 70), ("cartpole", 3), ("acrobot", 5),
    ("leg_swing", 2), ("leg_balance", 1), ("leg_balance", 70),  # 70: Pinocchio's parallel ABA
])  # fmt: skip
def test_the_c_stages_give_numpys_bits(robot, batch, monkeypatch):
    c = trajectory(robot, batch)
    monkeypatch.setattr(dynamics, "_rk4", None)  # the numpy lines of Dynamics._rk4
    plain = trajectory(robot, batch)
    for x, y in zip(c, plain):
        assert np.array_equal(x, y, equal_nan=True)
    assert np.isfinite(c[0]).all() and np.abs(c[1]).max() > 0  # it moved, and stayed finite


def test_an_acceleration_of_the_wrong_size_is_refused_in_words():
    q, v, tau = (np.zeros((2, 1)) for _ in range(3))
    outs = [np.empty((2, 1)) for _ in range(8)]
    with pytest.raises(TypeError, match="the acceleration must be a C-contiguous float64 array"):
        rk4.rk4(lambda q, v, tau: np.zeros((3, 1)), q, v, tau, 0.01, *outs)
    with pytest.raises(TypeError, match="tau must be"):
        rk4.rk4(lambda q, v, tau: q, q, v, np.zeros((2, 2)), 0.01, *outs)
    with pytest.raises(ZeroDivisionError):  # the callable's own error comes through
        rk4.rk4(lambda q, v, tau: 1 / 0, q, v, tau, 0.01, *outs)


def test_a_subclass_acceleration_in_any_layout_steps_as_numpy_does(monkeypatch):
    # a plugin's Dynamics may return its ABA in Fortran order (a transposed view), which the
    # C stages cannot read in place: they read a contiguous copy, and the numbers are numpy's
    class Transposed(dynamics.Dynamics):
        def acceleration(self, q, v, tau):
            return np.asfortranarray(super().acceleration(q, v, tau))

    cfg = compose_train_config(["robot=cartpole", "learner=ppo", "num_seeds=3"])
    env, _ = build(cfg)
    model = env.robot.model
    q, v = env.q_init.numpy().copy(), env.v_init.numpy().copy()
    tau = np.full((3, model.nv), 0.3)
    stepper = Transposed(model, 3)
    with pytest.raises(TypeError, match="acceleration"):  # read as it is, it would be refused
        rk4.rk4(stepper.acceleration, q, v, tau, 0.01, *np.empty((8, 3, model.nv)))
    c = stepper._rk4(q, v, tau, 0.01)
    monkeypatch.setattr(dynamics, "_rk4", None)
    plain = Transposed(model, 3)._rk4(q, v, tau, 0.01)
    assert all(np.array_equal(x, y) for x, y in zip(c, plain))

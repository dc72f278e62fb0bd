"""The leg chain's kinematics in one C call (robots/_leg_kinematics.c): the numpy lines (the
reference) to rounding, its rows independent of the batch, and the same trajectories either
way to rounding."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import torch

from framework.config import compose_train_config
from framework.trainer import build
from robots import leg_kinematics

c_kinematics = pytest.importorskip("robots._leg_kinematics", reason="built with a C compiler")


def _robot(name: str = "leg_balance", batch: int = 8):
    cfg = compose_train_config([f"num_seeds={batch}", "log.progress=false", f"robot={name}",
                                "learner=ppo"])  # fmt: skip
    return build(cfg)[0]


@pytest.fixture(scope="module")
def kinematics() -> leg_kinematics.ChainKinematics:
    return _robot().robot.kinematics


def test_the_c_call_is_the_chains_kinematics_to_rounding(kinematics):
    # whatever this machine's BLAS rounds, the C computes the same quantities: Pinocchio's
    # CoM and the top joint's placement on the re-rooted model
    robot = _robot().robot
    q = np.random.default_rng(0).uniform(-1.0, 1.0, (5, kinematics.n))
    com, top, _ = kinematics.chain(q)
    for i in range(len(q)):
        assert np.allclose(com[i], _whole_com(robot, q[i]), rtol=0, atol=1e-14)
        pin.forwardKinematics(robot.model, robot._data, q[i])
        placement = robot._data.oMi[robot.model.njoints - 1].homogeneous
        assert np.allclose(top[i], placement, rtol=0, atol=1e-14)


def _whole_com(robot, q: np.ndarray) -> np.ndarray:
    """Pinocchio's CoM of the moving chain, with the fixed foot's mass added."""
    moving = robot._masses.sum()
    com = pin.centerOfMass(robot.model, robot._data, q)
    return (moving * com + robot.foot.mass * robot.foot.lever) / (moving + robot.foot.mass)


@pytest.mark.parametrize("batch", [1, 3, 70, 1024])
def test_the_c_call_is_the_numpy_lines_to_rounding_and_its_rows_do_not_depend_on_b(
    kinematics, batch
):
    robot = _robot().robot
    reference = robot._r_up  # a strided view, as the robot passes it
    rng = np.random.default_rng(batch)
    q = rng.uniform(-3.0, 3.0, (batch, kinematics.n))
    q[0, 1] = np.nan  # a diverged member
    q[-1] = 0.0 if batch > 1 else q[-1]  # every sine 0: the exact zeros of the basis
    com, top, cos = kinematics.chain(q, reference)
    want, frames = kinematics.frames(q)
    np.testing.assert_allclose(com, want, rtol=0, atol=1e-14)
    np.testing.assert_allclose(top, frames[-1], rtol=0, atol=1e-14)
    tilt = leg_kinematics.tilt_cosine(reference, frames[-1][:, :3, :3])
    np.testing.assert_allclose(cos, tilt, rtol=0, atol=1e-14)
    assert np.isnan(com[0]).all() and np.isnan(cos[0]) and np.isfinite(com[1:]).all()
    for i in range(batch):  # each row alone: the same bits
        alone = kinematics.chain(q[i : i + 1], reference)
        assert all(np.array_equal(x[i : i + 1], y, equal_nan=True) for x, y in
                   zip((com, top, cos), alone))  # fmt: skip
    got = kinematics.cos_tilt_and_com(q, reference)
    assert np.array_equal(got[0], cos, equal_nan=True) and np.array_equal(got[1], com, True)
    # the cosine of the angle of R_refᵀ R_top, which Pinocchio's log3 gives
    angle = [np.linalg.norm(pin.log3(reference.T @ t[:3, :3])) for t in frames[-1][1:4]]
    np.testing.assert_allclose(cos[1:4], np.cos(angle), rtol=0, atol=1e-12)


def test_without_the_c_the_numpy_lines_run(kinematics, monkeypatch):
    monkeypatch.setattr(leg_kinematics, "_leg_kinematics", None)  # not built
    q = np.random.default_rng(1).uniform(-1.0, 1.0, (16, kinematics.n))
    com, top = kinematics.com_and_top(q)
    expected, frames = kinematics.frames(q)
    assert np.array_equal(com, expected) and np.array_equal(top, frames[-1])
    reference = pin.exp3(np.array([0.1, -0.2, 0.3]))
    cos, com = kinematics.cos_tilt_and_com(q, reference)
    want = leg_kinematics.tilt_cosine(reference, frames[-1][:, :3, :3])
    assert np.array_equal(cos, want) and np.array_equal(com, expected)


def _trajectory(name: str, batch: int, steps: int = 80) -> list[np.ndarray]:
    """Every state, reward, failure and sensor reading of a loop under random torques
    (failed members re-initialised)."""
    env = _robot(name, batch)
    g = torch.Generator().manual_seed(2)
    q, v, out = env.q_init.clone(), env.v_init.clone(), []
    for _ in range(steps):
        u = (torch.rand(batch, env.nu, generator=g, dtype=torch.float64) - 0.5) * 0.3 * env.tau_max
        q, v, reward, failed = env.transition(q, v, u)
        out += [x.numpy().copy() for x in (q, v, reward, failed, env.last_sensors)]
        q, v = env.reinit(q, v, failed)
    return out


@pytest.mark.parametrize(("name", "batch"), [("leg_balance", 70), ("leg_stand", 5)])
def test_the_loop_is_the_same_with_or_without_the_c_to_rounding(name, batch, monkeypatch):
    c = _trajectory(name, batch)
    monkeypatch.setattr(leg_kinematics, "_leg_kinematics", None)
    plain = _trajectory(name, batch)
    for x, y in zip(c, plain, strict=True):  # the same failures; states and sensors to 1e-9
        if x.dtype == bool:
            assert np.array_equal(x, y)
        else:
            np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-9)
    assert any(x.dtype == bool and x.any() for x in c)  # members failed: re-initialised rows


def test_bad_buffers_are_refused_in_words(kinematics):
    q = np.zeros((4, kinematics.n))
    args = (kinematics.basis, kinematics._lever_rows, kinematics.base, kinematics.mass)
    out = (np.empty((4, 3)), np.empty((4, 16)))
    with pytest.raises(TypeError, match="com must be a C-contiguous, writable float64 array"):
        c_kinematics.chain(q, *args, out[0].astype(np.float32), out[1], None, None)
    with pytest.raises(TypeError, match="x must be"):  # a row per member, n angles each
        c_kinematics.chain(np.zeros((4, kinematics.n + 1)), *args, *out, None, None)
    with pytest.raises(TypeError, match="reference must be a C-contiguous float64 array of 9"):
        c_kinematics.chain(q, *args, *out, np.eye(3)[:, :2].copy(), np.empty(4))
    with pytest.raises(TypeError, match="cos_tilt must be a C-contiguous, writable float64"):
        c_kinematics.chain(q, *args, *out, np.eye(3), None)
    with pytest.raises(TypeError, match="chain takes 9 arguments"):
        c_kinematics.chain(q)

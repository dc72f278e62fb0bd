"""The ground's wrench on the leg's foot in one C call (robots/_ground_wrench.c): Pinocchio's
RNEA of the chain on a free-flyer foot up to rounding, member by member, and a loop whose
states, rewards and failures are the same bits with or without it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from framework.config import compose_train_config
from framework.trainer import build
from robots import ground_wrench

c_wrench = pytest.importorskip("robots._ground_wrench", reason="built with a C compiler")


def _env(batch: int, **robot):
    overrides = [f"robot.{k}={v}" for k, v in robot.items()]
    cfg = compose_train_config([f"num_seeds={batch}", "log.progress=false", "robot=leg_balance",
                                "learner=ppo", *overrides])  # fmt: skip
    return build(cfg)[0]


@pytest.fixture(scope="module")
def wrench() -> ground_wrench.GroundWrench:
    return _env(4).robot.ground_wrench


def _states(batch: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (batch, 3))
    return q, rng.uniform(-8.0, 8.0, (batch, 3)), rng.uniform(-300.0, 300.0, (batch, 3))


@pytest.mark.parametrize("batch", [1, 3, 4, 5, 9, 1024])  # whole lanes of 4 and tails
def test_the_c_call_is_pinocchios_free_foot_rnea_to_rounding(wrench, batch):
    q, v, a = _states(batch, batch)
    got, want = wrench(q, v, a), wrench.pinocchio(q, v, a)
    assert wrench.compiled and got.shape == want.shape == (batch, 6)
    scale = np.abs(want).max(0) + np.abs(want).max()  # each component's, the largest's
    assert (np.abs(got - want) <= 1e-13 * scale).all()  # measured ≤ 2e-14
    if batch == 1024:  # another order of the same sums: other last bits somewhere
        assert not np.array_equal(got, want)


def test_the_wrench_is_newtons_and_eulers_laws_at_rest(wrench):
    # at rest, without acceleration, the ground holds the weight under the whole CoM: f = M g
    # up, n = c × f about the origin; the ankle holding it does not matter
    robot = _env(2).robot
    q = np.stack([robot.q_up, robot.q_up + 0.2])
    zero = np.zeros((2, 3))
    out = wrench(q, zero, zero)
    com, _ = robot.kinematics.com_and_top(q)
    weight = robot.kinematics.mass * 9.81
    np.testing.assert_allclose(out[:, :3], [[0, 0, weight]] * 2, rtol=0, atol=1e-10)
    np.testing.assert_allclose(out[:, 3:], np.cross(com, out[:, :3]), rtol=1e-12, atol=1e-10)


def test_a_diverged_member_stays_in_its_own_lane(wrench):
    q, v, a = _states(6, 7)
    clean = wrench(q, v, a)
    q[1, 2], a[4, 0] = np.nan, np.inf
    out = wrench(q, v, a)
    assert not np.isfinite(out[[1, 4]]).all(axis=1).any()
    kept = [0, 2, 3, 5]
    assert np.array_equal(out[kept], clean[kept])


@pytest.mark.parametrize("batch", [70, 1])
def test_a_loop_is_the_same_bit_for_bit_but_the_sensors_last_digits(batch, monkeypatch):
    def loop():
        env = _env(batch)
        g = torch.Generator().manual_seed(3)
        q, v, out, sensors = env.q_init.clone(), env.v_init.clone(), [], []
        for _ in range(60):
            u = (torch.rand(batch, env.nu, generator=g, dtype=torch.float64) - 0.5) * env.tau_max
            q, v, reward, failed = env.transition(q, v, 0.3 * u)
            out += [x.numpy().copy() for x in (q, v, reward, failed)]
            sensors.append(env.last_sensors.numpy().copy())
            q, v = env.reinit(q, v, failed)
        return out, np.array(sensors)

    c, c_sensors = loop()
    monkeypatch.setattr(ground_wrench, "_ground_wrench", None)  # Pinocchio's RNEA
    plain, plain_sensors = loop()
    assert all(np.array_equal(x, y) for x, y in zip(c, plain, strict=True))
    assert any(x.dtype == bool and x.any() for x in c)  # members failed: re-initialised rows
    np.testing.assert_array_equal(c_sensors[..., :2], plain_sensors[..., :2])  # the CoM
    np.testing.assert_allclose(c_sensors, plain_sensors, rtol=1e-9, atol=1e-9)


def test_bad_buffers_are_refused_in_words(wrench):
    q, v, a = _states(4, 0)
    args = (wrench._basis, wrench._axes, wrench._bodies, wrench._foot, wrench._gravity)
    with pytest.raises(TypeError, match="out must be a C-contiguous, writable float64 array"):
        c_wrench.wrench(q, v, a, *args, np.empty((4, 6), dtype=np.float32))
    with pytest.raises(TypeError, match="qd must be a C-contiguous float64 array of 12"):
        c_wrench.wrench(q, v[:, :2].copy(), a, *args, np.empty((4, 6)))
    with pytest.raises(TypeError, match="wrench takes 9 arguments"):
        c_wrench.wrench(q)


def test_an_empty_batch_gives_an_empty_wrench(wrench, monkeypatch):
    none = np.zeros((0, 3))
    assert wrench(none, none, none).shape == (0, 6)
    monkeypatch.setattr(ground_wrench, "_ground_wrench", None)
    assert wrench(none, none, none).shape == (0, 6)
    robot = _env(2).robot
    empty = torch.zeros(0, 3, dtype=torch.float64)
    assert robot.sensors(empty, empty, empty).shape == (0, 4)

"""PinocchioEnv: TorchRL specs, batching, integrators and partial resets."""

from __future__ import annotations

import math

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from framework.env import PinocchioEnv
from framework.robot import ROBOTS, make_robot


def make(name="pendulum", **kw):
    return PinocchioEnv(make_robot(ROBOTS.get(name).config_class()), **kw)


@pytest.mark.parametrize("batch_size", [1, 4])
def test_check_env_specs_every_robot(robot_name, batch_size):
    check_env_specs(make(robot_name, batch_size=batch_size))


def test_parallel_aba_matches_per_member_aba():
    serial = make(batch_size=70, parallel_threshold=10_000)
    parallel = make(batch_size=70, parallel_threshold=1)
    assert parallel.dynamics.parallel and not serial.dynamics.parallel
    g = torch.Generator().manual_seed(0)
    q = torch.rand(70, 1, generator=g, dtype=torch.float64) - 0.5
    v = torch.rand(70, 1, generator=g, dtype=torch.float64) - 0.5
    tau = 10 * torch.rand(70, 1, generator=g, dtype=torch.float64) - 5
    threads = torch.get_num_threads()
    a, b = serial.transition(q, v, tau), parallel.transition(q, v, tau)
    # the C++ parallel loop and the Python binding differ in the last bit (~1 ulp)
    torch.testing.assert_close(a[0], b[0], rtol=1e-13, atol=1e-13)
    torch.testing.assert_close(a[1], b[1], rtol=1e-13, atol=1e-13)
    assert torch.get_num_threads() == threads  # the libgomp pitfall is handled


@pytest.mark.parametrize("integrator,order", [("euler", 1), ("rk4", 4)])
def test_integrator_converges_at_its_order(integrator, order):
    """Error after 0.5 s against a fine RK4 reference shrinks like h^order."""
    ref = make(dt=0.5, integrator="rk4", substeps=4000)
    q0, v0 = torch.tensor([[0.2]], dtype=torch.float64), torch.tensor([[0.0]], dtype=torch.float64)
    tau = torch.tensor([[0.5]], dtype=torch.float64)
    q_ref = ref.transition(q0, v0, tau)[0].item()
    errors = []
    for n in (10, 20):
        env = make(dt=0.5, integrator=integrator, substeps=n)
        errors.append(abs(env.transition(q0, v0, tau)[0].item() - q_ref))
    assert math.log2(errors[0] / errors[1]) == pytest.approx(order, abs=0.3)


def test_actions_are_clipped_to_the_effort_limit():
    env = make()
    q, v = env.q_init.clone(), env.v_init.clone()
    big = env.transition(q, v, torch.tensor([[100.0]], dtype=torch.float64))
    at_limit = env.transition(q, v, torch.tensor([[5.0]], dtype=torch.float64))
    assert torch.equal(big[0], at_limit[0])


def test_failure_terminates_and_partial_reset_reinitialises_only_failed_members():
    env = make(batch_size=2)
    td = env.reset()
    td["q"] = torch.tensor([[0.29], [0.0]], dtype=torch.float64)
    td["v"] = torch.tensor([[3.0], [0.0]], dtype=torch.float64)
    td["action"] = torch.zeros(2, 1, dtype=torch.float64)
    out = env.step(td)["next"]
    assert out["terminated"].flatten().tolist() == [True, False]
    assert out["reward"][0].item() < 0 < out["reward"][1].item()
    reset = env.reset(out.set("_reset", out["terminated"].clone()))
    assert reset["q"][0].item() == 0.011 and reset["v"][0].item() == 0.001
    assert reset["q"][1].item() == out["q"][1].item()


def test_bad_integrator_is_refused():
    with pytest.raises(ValueError, match="env.integrator='midpoint'; allowed: euler, rk4"):
        make(integrator="midpoint")


class _SensedPendulum(ROBOTS.get("pendulum")):
    """The pendulum with one sensor, the torque it was given, failing above 1 N·m."""

    def sensor_names(self):
        return ["tau_seen"]

    def sensors(self, q, v, tau):
        return tau.clone()

    def sensor_failure(self, sensors):
        return sensors[:, 0].abs() > 1.0


def test_sensors_are_read_under_the_clipped_torque_and_can_fail_a_transition():
    robot = _SensedPendulum(ROBOTS.get("pendulum").config_class())
    env = PinocchioEnv(robot, batch_size=3)
    q, v = env.q_init.clone(), env.v_init.clone()
    tau = torch.tensor([[0.5], [2.0], [50.0]], dtype=torch.float64)
    _, _, _, failed = env.transition(q, v, tau)
    assert env.last_sensors[:, 0].tolist() == [0.5, 2.0, 5.0]  # 50 clipped to the 5 N·m limit
    assert failed.tolist() == [False, True, True]  # the state is fine; the sensor fails it
    check_env_specs(env)
    td = env.rand_step(env.reset())
    assert td["next", "sensors"].shape == (3, 1)


def test_set_seed_seeds_the_starts_member_by_member():
    # item 8 of issue 29: _set_seed seeded a generator nothing read
    from framework.trainer import build
    from tests.conftest import train_config

    over = ("starts.mode=uniform", "pushes.rate=2.0", "pushes.size=[0.3]")
    env, _ = build(train_config(*over, "num_seeds=3"))
    check_env_specs(env)

    def starts(seed: int) -> torch.Tensor:
        env.set_seed(seed)
        td = env.reset()
        return torch.cat((td["q"], td["v"]), -1)

    one, two = starts(1), starts(2)
    assert not torch.equal(one, two)
    assert torch.equal(starts(1), one)  # the same seed, the same starts
    alone, _ = build(train_config(*over, "num_seeds=1"))
    alone.set_seed(3)  # member 2 of set_seed(1) draws from seed 3
    x = alone.reset()
    assert torch.equal(one[2], torch.cat((x["q"], x["v"]), -1)[0])
    env.set_seed(1)
    p1 = torch.stack([env.pushes.next() for _ in range(200)])
    env.set_seed(1)
    assert torch.equal(torch.stack([env.pushes.next() for _ in range(200)]), p1) and p1.any()

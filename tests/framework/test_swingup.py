"""The swing-up task (robot.task=swingup), its energy reference and its evaluation."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import torch

from framework.config import EvalConfig
from framework.control.energy import EnergySwingUp
from framework.control.evaluation import evaluate_controllers
from framework.control.rollout import closed_loop
from framework.errors import ConfigError
from framework.robot import ROBOTS, make_robot
from framework.swingup import SwingUp, wrap
from framework.trainer import build
from tests.conftest import train_config

SWINGUPS = ("pendulum", "cartpole", "acrobot")


def swingup_robot(name: str, **fields):
    cfg = ROBOTS.get(name).config_class()
    cfg.task = "swingup"
    for key, value in fields.items():
        setattr(cfg, key, value)
    return make_robot(cfg)


def test_an_unknown_task_is_refused_naming_the_robots_tasks():
    cfg = ROBOTS.get("leg_balance").config_class()
    cfg.task = "swingup"
    with pytest.raises(ConfigError, match=r"robot.task='swingup'.*a task of leg_balance: balance"):
        make_robot(cfg)
    cfg = ROBOTS.get("pendulum").config_class()
    cfg.task = "flip"
    with pytest.raises(ConfigError, match="a task of pendulum: balance, swingup"):
        make_robot(cfg)


def test_the_balance_task_is_the_robots_own_class():
    robot = make_robot(ROBOTS.get("pendulum").config_class())
    assert type(robot) is ROBOTS.get("pendulum") and robot.goal(None, None) is None


@pytest.mark.parametrize("name", SWINGUPS)
def test_the_height_is_pinocchios_potential_energy_normalised(name):
    robot = swingup_robot(name)
    g = torch.Generator().manual_seed(3)
    q = (torch.rand(64, robot.model.nq, generator=g, dtype=torch.float64) - 0.5) * 8
    p_hang, p_up = robot.potential_range
    data = robot.model.createData()
    p = torch.tensor(
        [pin.computePotentialEnergy(robot.model, data, x) for x in q.numpy()], dtype=torch.float64
    )
    assert torch.allclose(robot.height(q), (p - p_hang) / (p_up - p_hang), rtol=0, atol=1e-12)
    assert robot.height(robot.q_hanging[None]).item() == pytest.approx(0.0, abs=1e-12)
    assert robot.height(robot.q_up[None]).item() == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("name", SWINGUPS)
def test_the_observation_wraps_the_angles_and_gives_the_state_back(name):
    robot = swingup_robot(name)
    g = torch.Generator().manual_seed(4)
    q = (torch.rand(16, robot.model.nq, generator=g, dtype=torch.float64) - 0.5) * 12
    v = torch.randn(16, robot.model.nv, generator=g, dtype=torch.float64)
    x = robot.observation(q, v)
    assert x.shape[-1] == robot.model.nq + len(robot.wrapped_q) + robot.model.nv
    assert len(robot.state_names()) == x.shape[-1]
    q2, v2 = robot.state_from_observation(x)
    w = robot.wrapped_q
    assert torch.allclose(wrap(q2[:, w] - q[:, w]), torch.zeros_like(q[:, w]), atol=1e-12)
    assert torch.equal(v2, v)
    turned = q.clone()
    turned[:, w] += 2 * math.pi  # a whole turn is the same observation
    assert torch.allclose(robot.observation(turned, v), x, rtol=0, atol=1e-12)


def test_the_swingup_starts_hanging_and_the_box_spans_the_circle():
    robot = swingup_robot("pendulum")
    q, v = robot.initial_state()
    assert abs(abs(q.item()) - math.pi) < 1e-12 and v.item() == 0.0
    low, high = robot.start_box()
    assert low == [-math.pi, -2.0] and high == [math.pi, 2.0]
    env, _ = build(train_config("learner=ppo", "robot.task=swingup"))
    assert not env.robot.failure(torch.tensor([[math.pi / 2]]), torch.zeros(1, 1)).any()


def test_the_energy_reference_swings_the_pendulum_up_from_hanging():
    # energy balance: E_up − E_hanging = 2 m g l = 19.62 J is put in by u θ̇ with |u| ≤ 5 N·m,
    # so the pendulum travels at least 19.62 / 5 = 3.92 rad before it is upright; the task asks
    # it upright within reach_seconds = 10 s, and held to the end
    env, _ = build(train_config("learner=ppo", "robot.task=swingup"))
    robot, dt = env.robot, env.dt
    ref = EnergySwingUp(robot, dt)
    q0, v0 = robot.initial_state()
    roll = closed_loop(env.__class__(robot, 1, dt), ref, q0[None], v0[None], round(15 / dt))
    x = roll.q[:, 0, 0]
    energy = np.array(
        [ref.energy(q.numpy(), v.numpy()) for q, v in zip(roll.q[:, 0], roll.v[:, 0])]
    )
    upright = robot.goal(roll.q[:, 0], roll.v[:, 0])
    entered = int((~upright).nonzero().max()) + 1  # in the region for good from this state
    assert entered * dt <= robot.goal_seconds
    travel = (x[1 : entered + 1] - x[:entered]).abs().sum().item()
    assert travel >= 2 * 9.81 / 5.0 - 1e-9
    assert roll.u.abs().max() <= 5.0 + 1e-12
    pumping = ~upright[:-1]
    rise = np.diff(energy)[pumping.numpy()]
    assert (rise > -1e-3).all()  # E never falls while pumped (RK4's error: < 1 mJ a step)
    assert abs(energy[-1] - ref.e_up) < 1e-3  # caught and held upright at rest


def test_spongs_reference_swings_the_acrobot_up_from_near_hanging():
    # Spong (1996): the total energy pumped through the elbow's rate, caught by the LQR where
    # its cost-to-go is below 10⁴; 8 starts within ±0.05 rad of hanging, at rest, 30 s
    env, _ = build(train_config("learner=ppo", "robot=acrobot", "robot.task=swingup",
                                "env.dt=0.05"))  # fmt: skip
    robot, dt = env.robot, env.dt
    ref = EnergySwingUp(robot, dt)
    q0, _ = robot.initial_state()
    g = torch.Generator().manual_seed(0)
    q = q0 + 0.05 * torch.randn(8, 2, generator=g, dtype=torch.float64)
    roll = closed_loop(env.__class__(robot, 8, dt), ref, q, torch.zeros(8, 2, dtype=torch.float64),
                       round(30 / dt))  # fmt: skip
    upright = torch.stack([robot.goal(roll.q[k], roll.v[k]) for k in range(len(roll.q))])
    held = upright[round(25 / dt) :].all(0)  # upright for the last 5 s
    assert held.sum() >= 7, held.tolist()
    assert roll.u.abs().max() <= 20.0 + 1e-12  # within the elbow's effort limit


def test_the_basin_holds_a_start_only_if_it_is_upright_from_reach_seconds_on():
    # with 100 N·m, a computed torque u = −g sin θ − 4 wrap(θ) − 4 θ̇ makes θ̈ = −4θ − 4θ̇ from
    # anywhere: every start is upright within ~2.5 s; zero torque holds none of them
    env, _ = build(train_config("learner=ppo", "robot.task=swingup", "robot.effort_limit=100"))

    def pd(obs):
        th = torch.atan2(obs[:, 1], obs[:, 0])
        return (-9.81 * torch.sin(th) - 4 * th - 4 * obs[:, 2]).unsqueeze(-1)

    def zero(obs):
        return torch.zeros(len(obs), 1, dtype=torch.float64)

    cfg = EvalConfig(seconds=12.0, starts="grid", grid_points=7)
    b = evaluate_controllers(env, [pd, zero], cfg)
    assert len(b.starts.q) == 7 * 7  # the circle's grid leaves out +π (it is −π)
    assert b.basin.tolist() == [1.0, 0.0]
    reach = b.members.reach[0]
    # the linear loop from each start, at a fine step: when it enters the region for good
    th0, w0 = b.starts.offset[:, 0], b.starts.offset[:, 1]
    t = torch.arange(0, 12, 1e-3, dtype=torch.float64)[:, None]
    th = (th0 + (w0 + 2 * th0) * t) * torch.exp(-2 * t)  # θ̈ = −4θ − 4θ̇: double pole −2
    w = (w0 - 2 * (w0 + 2 * th0) * t) * torch.exp(-2 * t)
    outside = (th.abs() > 0.3) | (w.abs() > 2.0)
    last = (outside * torch.arange(len(t))[:, None]).amax(0)
    expected = (last + 1) * 1e-3
    # the sampled loop (torque held over 0.01 s) against the continuous one, on the starts
    # whose path does not cross ±π (where wrap(θ) turns the controller around)
    inside = (th.abs() < math.pi).all(0)
    assert inside.sum() >= 40
    assert (reach - expected)[inside].abs().max() <= 4 * env.dt
    s = b.summary()
    assert s["eval_reference"] == "reference" and "basin_lqr" not in s
    assert s["time_to_goal"][1] is None and s["time_to_goal"][0] == pytest.approx(
        float(reach.median()), abs=1e-12
    )
    assert s["torque"][1] == 0.0 and s["basin_reference"] == 1.0


def test_a_horizon_that_leaves_no_time_upright_is_refused():
    env, _ = build(train_config("learner=ppo", "robot.task=swingup"))
    with pytest.raises(ConfigError, match="eval.seconds=10.0 is invalid"):
        evaluate_controllers(env, [lambda x: torch.zeros(len(x), 1)], EvalConfig(seconds=10.0))


def test_the_energy_reference_refuses_a_balance_task():
    robot = make_robot(ROBOTS.get("pendulum").config_class())
    with pytest.raises(ConfigError, match="robot.task"):
        EnergySwingUp(robot, 0.01)


@pytest.mark.parametrize("field, value", [("upright_angle", 4.0), ("reach_seconds", 0.0),
                                          ("rate_cost", -1.0), ("reference_law", "pid"),
                                          ("reference_catch", -1.0),
                                          ("reference_angle_weight", 0.0)])  # fmt: skip
def test_bad_swingup_fields_are_refused(field, value):
    cfg = ROBOTS.get("pendulum").config_class()
    cfg.task = "swingup"
    setattr(cfg.swingup, field, value)
    with pytest.raises(ConfigError, match=f"robot.swingup.{field}"):
        make_robot(cfg)


def test_a_swingup_is_a_subclass_of_its_balance_robot():
    robot = swingup_robot("cartpole")
    assert isinstance(robot, SwingUp) and isinstance(robot, ROBOTS.get("cartpole"))
    x = torch.tensor([[2.5, 0.0], [0.0, 1.0]], dtype=torch.float64)
    assert robot.failure(x, torch.zeros(2, 2)).tolist() == [True, False]  # the track only


def test_learner_reference_is_the_energy_reference_row_of_the_evaluation():
    from framework.control.evaluation import evaluate_run
    from framework.trainer import train

    cfg = train_config("learner=reference", "robot.task=swingup", "env.dt=0.05", "sim_time=2",
                       "num_seeds=2", "eval.seconds=15", "eval.grid_points=5")  # fmt: skip
    s = evaluate_run(train(cfg))
    assert s["eval_reference"] == "reference"
    assert s["basin"] == [s["basin_reference"]] * 2 and s["basin_reference"] > 0.9
    assert s["basin_vs_reference"] == [1.0, 1.0]
    assert s["time_to_goal"] == [s["time_to_goal_reference"]] * 2


def test_learner_reference_refuses_a_balance_task():
    from framework.trainer import train

    with pytest.raises(ConfigError, match="robot.task"):
        train(train_config("learner=reference", "sim_time=0.1", "eval.enabled=false"))


def test_a_robot_with_no_potential_minimum_and_maximum_is_refused(tmp_path, reliability):
    # the paper's pendulum turned about the vertical axis: its potential energy is the same at
    # every angle, so there is no hanging state below an upright one to swing between
    urdf = (Path(ROBOTS.get("pendulum").config_class().urdf).read_text()
            .replace('<axis xyz="0 1 0"/>', '<axis xyz="0 0 1"/>')
            .replace('<origin xyz="0 0 1" rpy="0 0 0"/>\n      <mass',
                     '<origin xyz="1 0 0" rpy="0 0 0"/>\n      <mass'))  # fmt: skip
    assert '<origin xyz="1 0 0"' in urdf
    (tmp_path / "flat.urdf").write_text(urdf)
    with pytest.raises(ConfigError) as err:
        swingup_robot("pendulum", urdf=str(tmp_path / "flat.urdf"))
    message = str(err.value)
    reliability("`robot.task=swingup` on a pendulum about the vertical", "ConfigError naming "
                "robot.task, one line", message)  # fmt: skip
    assert message.startswith("robot.task='swingup' is invalid") and "above its hanging" in message
    assert "\n" not in message

"""Under-actuated robots: u has one entry per actuated dof, τ = Sᵀu, and the LQR balances them."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import torch

from framework.control.evaluation import evaluate
from framework.env import PinocchioEnv
from framework.errors import ConfigError
from framework.robot import ROBOTS, make_robot
from framework.trainer import build
from tests.conftest import train_config

PINRL_TRAIN = str(Path(sys.executable).with_name("pinrl-train"))
ACTUATED = {"cartpole": (["slider"], [0]), "acrobot": (["elbow"], [1])}


def robot(name: str, **fields):
    return make_robot(ROBOTS.get(name).config_class(**fields))


@pytest.mark.parametrize("name", sorted(ACTUATED))
def test_the_action_has_one_entry_per_actuated_dof_and_passive_joints_get_no_torque(name):
    r = robot(name)
    joints, dofs = ACTUATED[name]
    assert r.cfg.actuated_joints == joints and r.nu == 1 and r.actuated_dofs.tolist() == dofs
    env = PinocchioEnv(r, batch_size=3)
    assert env.action_spec.shape == (3, 1) and env.tau_max.shape == (1,)
    g = torch.Generator().manual_seed(0)
    q = 0.05 * torch.randn(3, 2, generator=g, dtype=torch.float64)
    v = 0.1 * torch.randn(3, 2, generator=g, dtype=torch.float64)
    u = torch.tensor([[1.5], [-30.0], [0.0]], dtype=torch.float64)  # the second is clipped
    q1, v1, *_ = env.transition(q, v, u)
    data = r.model.createData()
    for i in range(3):  # one explicit Euler step of ABA with τ = Sᵀ clip(u), dt = 1e-5
        e = PinocchioEnv(r, batch_size=1, dt=1e-5, integrator="euler")
        qe, ve, *_ = e.transition(q[i : i + 1], v[i : i + 1], u[i : i + 1])
        tau = np.zeros(2)
        tau[dofs[0]] = float(u[i, 0].clamp(-env.tau_max[0], env.tau_max[0]))
        a = pin.aba(r.model, data, q[i].numpy(), v[i].numpy(), tau)
        np.testing.assert_allclose((ve[0] - v[i]).numpy() / 1e-5, a, rtol=1e-9, atol=1e-9)
    assert torch.isfinite(q1).all() and torch.isfinite(v1).all()


@pytest.mark.parametrize("name", sorted(ACTUATED))
def test_the_lqr_balances_from_offsets_across_the_start_box(name):
    """The LQR with its saturated u holds the robot from a sample of its start box for 10 s."""
    cfg = train_config(f"robot={name}", "learner=lqr", "sim_time=1", "eval.samples=64",
                       "eval.seconds=10", "log.figures=false")  # fmt: skip
    env, learner = build(cfg)
    basin = evaluate(env, learner, cfg.eval, lqr=False)
    held = float(basin.held.double().mean())
    assert held >= 0.95, held  # cartpole: all, acrobot: 97 % at 5 s (its basin is small)


def test_a_run_writes_one_command_column_and_the_linearisation_uses_b_s(tmp_path):
    p = subprocess.run([PINRL_TRAIN, "robot=cartpole", "learner=lqr", "sim_time=2",
                        "log.progress=false", f"hydra.run.dir={tmp_path / 'run'}"],
                       capture_output=True, text=True, timeout=300)  # fmt: skip
    assert p.returncode == 0, p.stderr
    header = (tmp_path / "run" / "metrics.csv").read_text().splitlines()[0].split(",")
    assert "F" in header and not any(c.startswith("u_") for c in header)
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["failures"] == [0] and s["basin_vs_lqr_median"] == 1.0


@pytest.mark.parametrize("joints,expected", [
    (["wheel"], "robot.actuated_joints='wheel' is invalid; allowed: joints of the model: "
                "['slider', 'hinge']"),
    ([], "robot.actuated_joints=[] is invalid; allowed: null (all) or joint names of "
         "['slider', 'hinge']"),
    (["hinge"], "robot.actuated_joints='hinge' is invalid; allowed: joints whose URDF effort "
                "limit is > 0 (or set robot.effort_limit)"),
])  # fmt: skip
def test_bad_actuation_is_one_line_naming_the_field(joints, expected, tmp_path, reliability):
    with pytest.raises(ConfigError) as exc:
        robot("cartpole", actuated_joints=joints)
    assert str(exc.value) == expected
    arg = "[" + ",".join(joints) + "]"
    p = subprocess.run([PINRL_TRAIN, "robot=cartpole", f"robot.actuated_joints={arg}",
                        f"hydra.run.dir={tmp_path / 'run'}"], capture_output=True, text=True,
                       timeout=300)  # fmt: skip
    assert p.returncode == 2 and p.stderr == f"pinrl-train: error: {expected}\n"
    assert not (tmp_path / "run").exists()
    reliability(
        f"robot.actuated_joints={arg} (cartpole)",
        "exit 2, one line, nothing written",
        p.stderr.strip(),
    )


def test_an_equilibrium_that_needs_a_passive_torque_is_refused():
    from framework.control.linearize import linearize

    r = robot("acrobot")
    with pytest.raises(ValueError, match="needs torque on the passive joint"):
        linearize(r, q_eq=[0.2, 0.0], v_eq=[0.0, 0.0])  # the tilted shoulder needs a motor

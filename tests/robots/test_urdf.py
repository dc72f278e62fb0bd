"""robot=urdf: example-robot-data and URDF models from config, their tasks, the tools, bad input."""

from __future__ import annotations

import subprocess
import sys
from copy import deepcopy
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

import framework.ecosystem.gym  # noqa: F401  (registers pinrl/urdf-v0)
from framework.config import compose_train_config
from framework.control.evaluation import evaluate_run
from framework.control.lqr import lqr_controller
from framework.control.rollout import closed_loop
from framework.trainer import build, train
from tests.conftest import train_config
from tests.framework.test_cli import run

BIN = Path(sys.executable).parent
PANDA = ["robot.erd=panda", "+robot.locked_joints.panda_finger_joint1=0.02",
         "+robot.locked_joints.panda_finger_joint2=0.02", "eval.seconds=10"]  # fmt: skip
ROBOTS = {
    "ur5": ["robot.erd=ur5"],
    "panda": PANDA,
    "z1": ["robot.erd=z1", "+robot.locked_joints.jointGripper=0.0", "eval.seconds=15"],
    "double_pendulum": ["robot.erd=double_pendulum", "robot.effort_limit=5"],
    "double_pendulum, joint1 passive": ["robot.erd=double_pendulum", "robot.effort_limit=5",
                                        "robot.task=balance", "robot.actuated_joints=[joint2]"],
}  # fmt: skip
"""Three fixed-base arms, the double pendulum, and one robot with a passive joint."""
ARMS = ("ur5", "panda", "z1")


@pytest.mark.parametrize("name", list(ROBOTS))
def test_an_example_robot_data_model_trains_and_is_evaluated_against_its_lqr(name):
    """PPO trains on each model from config alone; the evaluation runs it and the LQR from the
    start box (±0.1 rad, ±0.5 rad/s around the posture) and the LQR holds every fixed-base
    arm's box starts against gravity."""
    cfg = compose_train_config(
        [
            "robot=urdf",
            *ROBOTS[name],
            "learner=ppo",
            "num_envs=2",
            "sim_time=0.5",
            "log.progress=false",
            "log.figures=false",
            "log.members=0",
            "checkpoint_every=0",
            "eval.samples=64",
        ]  # fmt: skip
    )
    r = train(cfg)
    s = evaluate_run(r)
    assert s["eval_starts"] > 0 and 0.0 <= s["basin"][0] <= 1.0
    assert s["basin_lqr"] > 0.5, s["basin_lqr"]
    if name in ARMS:
        assert s["basin_lqr"] == 1.0
    q_eq, _, u_eq = r.env.robot.equilibrium()
    if name.endswith("passive"):  # the upright found: gravity loads neither joint
        assert np.abs(u_eq).max() < 1e-9 and r.env.robot.nu == 1


def test_reach_brings_the_frame_to_the_target_and_the_lqr_holds_it_there():
    """task=reach: the IK posture puts the tip 10 cm along x from where it was; the LQR brings
    the tip from the fixed start to within 1 mm of the target."""
    env, _ = build(compose_train_config(["robot=urdf", *PANDA, "robot.task=reach",
                                         "learner=lqr", "log.progress=false"]))  # fmt: skip
    robot = env.robot
    assert robot.frame == "panda_hand_tcp"
    law = lqr_controller(robot, env.dt)
    out = closed_loop(env, law, env.q_init, env.v_init, 300, reinit=False, record=True)
    assert bool(out.held.all())
    assert float(robot.task_error(out.q[-1:, 0], out.v[-1:, 0])[0]) < 1e-3
    start = robot.task_error(env.q_init, env.v_init)
    assert float(start[0]) > 1e-3


def test_the_gymnasium_id_makes_any_model_with_its_task():
    """gymnasium.make("pinrl/urdf-v0", erd="panda", task="reach") steps the panda's reach."""
    env = gym.make("pinrl/urdf-v0", erd="panda", task="reach")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (18,) and env.action_space.shape == (9,)
    obs, reward, terminated, truncated, _ = env.step(np.zeros(9, dtype=np.float32))
    assert np.isfinite(obs).all() and 0.0 < reward <= 2.0 and not terminated  # two terms


def test_every_tool_runs_on_a_robot_described_only_in_yaml(tmp_path):
    """pinrl-train, pinrl-eval and pinrl-export on robot=urdf; a resumed run ends bit for bit
    as the uninterrupted one."""
    run_dir = tmp_path / "ur5"
    proc = run(tmp_path, "robot=urdf", "robot.erd=ur5", "learner=ppo", "num_envs=2",
               "sim_time=0.5", "log.progress=false", "log.figures=false", "eval.samples=32",
               f"hydra.run.dir={run_dir}")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    for tool, args in (
        ("pinrl-eval", ["--samples", "32"]),
        ("pinrl-export", ["--format", "c", "--out", str(tmp_path / "c")]),
    ):
        proc = subprocess.run([str(BIN / tool), str(run_dir), *args], capture_output=True,
                              text=True, timeout=300)  # fmt: skip
        assert proc.returncode == 0, proc.stderr
    assert list((tmp_path / "c").iterdir())
    over = ("robot=urdf", "learner=ppo", "sim_time=1", "num_envs=2", "learner.rollout_steps=16",
            "learner.minibatch_size=16", "checkpoint_every=50", "starts.mode=uniform")  # fmt: skip
    saved = []
    full = train(train_config(*over), on_checkpoint=lambda c: saved.append(deepcopy(c)))
    resumed = train(train_config(*over), resume=saved[0])
    assert saved[0]["step"] == 50 and resumed.failure_steps == full.failure_steps
    assert torch.equal(full.q, resumed.q) and torch.equal(full.v, resumed.v)


NO_JOINT = '<robot name="r"><link name="a"/></robot>'
MESHED = """<robot name="m">
  <link name="base"/>
  <joint name="j" type="revolute"><parent link="base"/><child link="arm"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="20" velocity="10"/></joint>
  <link name="arm">
    <inertial><origin xyz="0 0 0.5"/><mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><mesh filename="package://missing/arm.stl"/></geometry></visual>
  </link>
</robot>
"""
BAD = [
    (["robot.urdf=URDF:<robot"], "robot.urdf", "malformed URDF"),
    (["robot.urdf=URDF:" + NO_JOINT], "robot.urdf", "no joint"),
    (["robot.erd=ur55"], "robot.erd='ur55'", "ur5"),
    (["robot.posture=[0.0, 0.1]"], "robot.posture", "6 finite joint positions"),
    (["robot.posture=[0, 0, 4, 0, 0, 0]"], "robot.posture", "elbow_joint"),
    (["robot.erd=panda", "robot.posture=ready"], "robot.posture='ready'", "default"),
    (["robot.task=reach", "robot.frame=hand"], "robot.frame='hand'", "tool0"),
    (["robot.actuated_joints=[shoulder_lift_joint,elbow_joint,wrist_1_joint,wrist_2_joint,"
      "wrist_3_joint]", "learner=lqr"], "robot.actuated_joints",
     "λ = 0 along v_shoulder_pan_joint is uncontrollable"),
    (["robot.root=floating"], "robot.root='floating'", "fixed, free, planar"),
    (["+robot.locked_joints.elbow=0.1"], "robot.locked_joints='elbow'", "shoulder_pan_joint"),
]  # fmt: skip


@pytest.mark.parametrize(("args", "field", "expected"), BAD, ids=[b[1] for b in BAD])
def test_bad_input_is_one_line_naming_the_field_and_writes_nothing(
    tmp_path, args, field, expected, reliability
):
    args = list(args)
    for i, a in enumerate(args):
        if a.startswith("robot.urdf=URDF:"):
            path = tmp_path / "robot.urdf"
            path.write_text(a[len("robot.urdf=URDF:") :])
            args[i] = f"robot.urdf={path}"
    before = sorted(p.name for p in tmp_path.rglob("*"))
    proc = run(tmp_path, "robot=urdf", *args, "sim_time=0.5", "log.progress=false")
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert field in lines[0] and expected in lines[0], lines[0]
    assert "Traceback" not in proc.stderr
    assert sorted(p.name for p in tmp_path.rglob("*")) == before
    reliability(f"robot=urdf {' '.join(args)}", "exit 2, one line, nothing written",
                f"exit 2: {lines[0]}")  # fmt: skip


def test_missing_meshes_stop_the_animation_in_one_line_not_training(tmp_path):
    """A URDF whose mesh is not there trains (meshes are not read); pinrl-animate says so."""
    urdf = tmp_path / "meshed.urdf"
    urdf.write_text(MESHED)
    run_dir = tmp_path / "run"
    proc = run(tmp_path, "robot=urdf", f"robot.urdf={urdf}", "learner=lqr", "sim_time=0.5",
               "log.progress=false", "log.figures=false", f"hydra.run.dir={run_dir}")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    proc = subprocess.run([str(BIN / "pinrl-animate"), str(run_dir), "--seconds", "0.5"],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "robot.urdf: its meshes cannot be loaded" in lines[0]
    assert not (run_dir / "animation").exists()


def test_a_free_flyer_root_is_refused_for_hold_under_gravity_and_holds_without_it():
    """robot.root=free adds a free-flyer the actuators do not drive: under gravity nothing
    holds the posture (one line naming the root's dofs); with gravity 0 the posture is held."""
    from framework.errors import ConfigError

    with pytest.raises(ConfigError, match="robot.posture.*root_joint"):
        build(compose_train_config(["robot=urdf", "robot.root=free", "learner=lqr"]))
    env, _ = build(compose_train_config(["robot=urdf", "robot.root=free", "robot.gravity=0",
                                         "learner=ppo", "eval.enabled=false"]))  # fmt: skip
    robot = env.robot
    assert robot.model.nq == robot.model.nv + 1 == 13 and robot.nu == 6
    q, v, u = robot.equilibrium()
    assert np.abs(u).max() == 0.0
    low, high = robot.start_box()
    assert high[:6] == [0.0] * 6 and high[6] == 0.1
    assert not robot.failure(torch.from_numpy(q)[None], torch.from_numpy(v)[None])[0]


def test_a_sweep_over_example_robot_data_arms_runs_each_job_and_its_summary(tmp_path):
    import csv
    import json

    train_cli = str(Path(sys.executable).with_name("pinrl-train"))
    proc = subprocess.run([train_cli, "-m", "robot=urdf", "robot.erd=ur5,ur10", "learner=lqr",
                           "sim_time=0.5", "log.figures=false", "log.progress=false",
                           "eval.samples=16", f"hydra.sweep.dir={tmp_path / 'sweep'}"],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    with open(tmp_path / "sweep" / "sweep_summary.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(r["robot.erd"], r["status"]) for r in rows] == [("ur5", "ok"), ("ur10", "ok")]
    for r in rows:
        s = json.loads((tmp_path / "sweep" / r["job"] / "summary.json").read_text())
        assert s["basin_lqr"] == 1.0 and float(r["success_rate"]) == s["success_rate"] == 1.0


def test_a_six_joint_arms_figures_lay_out_with_one_entry_for_the_reference(tmp_path):
    """The paper's figures of a UR5 run (12 states, 6 torques, each beside the LQR's dashed
    line): matplotlib lays them out without a warning, the legend has one entry for all the
    reference's lines and at most six rows a column."""
    import warnings

    from framework.control.reference import lqr_reference
    from framework.plots import LEGEND_ROWS, _draw, paper_figures

    r = train(train_config("robot=urdf", "learner=ppo", "sim_time=0.2", "eval.enabled=false"))
    reference = lqr_reference(r.env, r.log.shape[0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # tight_layout's "cannot make Axes height small enough"
        paths = paper_figures(r, tmp_path, reference)
    assert (tmp_path / "overview.png") in paths
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    _draw(ax, r, r.env.robot.state_names(), reference=reference)
    legend = ax.get_legend()
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels.count("LQR reference") == 1 and len(labels) == 13
    assert legend._ncols == -(-13 // LEGEND_ROWS)
    plt.close(fig)

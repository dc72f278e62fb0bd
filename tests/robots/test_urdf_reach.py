"""robot=urdf task=reach with robot.target_box: a target drawn at each start (a task command),
observed by the controller, followed by the LQR's set point, through every tool."""

from __future__ import annotations

import json
import subprocess
import sys
from copy import deepcopy
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

import framework.ecosystem.gym  # noqa: F401  (registers pinrl/urdf-v0)
from framework.commands import Commands
from framework.config import compose_train_config
from framework.control.lqr import lqr_controller
from framework.control.rollout import closed_loop
from framework.trainer import build, train
from tests.conftest import train_config
from tests.framework.test_cli import run

BIN = Path(sys.executable).parent
TARGET = [0.6, 0.2, 0.3]
BOX = [0.05, 0.05, 0.05]
REACH = ["robot=urdf", "robot.erd=ur5", "robot.task=reach", f"robot.target={TARGET}",
         f"robot.target_box={BOX}"]  # fmt: skip
"""The UR5's tool to targets within ±5 cm of (0.6, 0.2, 0.3) m."""


def test_the_lqr_brings_each_robot_to_its_own_drawn_target():
    """Eight robots from the fixed start, each with its own target from the box: the LQR's
    set point follows each one's target, and every tool ends within 1 mm of its own."""
    env, _ = build(compose_train_config([*REACH, "learner=lqr", "num_envs=8",
                                         "log.progress=false"]))  # fmt: skip
    robot = env.robot
    env.commands.restart()
    targets = env.commands.values.clone()
    assert targets.shape == (8, 3) and len({tuple(t.tolist()) for t in targets}) == 8
    low, high = (torch.tensor(x) for x in robot.command_box())
    assert bool(((targets >= low) & (targets <= high)).all())
    obs = env.observe(env.q_init, env.v_init)
    assert obs.shape == (8, 12 + 3) and torch.equal(obs[:, -3:], targets)
    law = lqr_controller(robot, env.dt)
    out = closed_loop(env, law, env.q_init, env.v_init, 500, reinit=False, record=True)
    assert bool(out.held.all())
    err = env.task_error(out.q[-1], out.v[-1])
    assert float(err.max()) < 1e-3, err
    start = env.task_error(env.q_init, env.v_init)
    assert float(start.min()) > 5e-3  # each had somewhere to go
    # its error measured against another robot's target is not small: the targets are its own
    other = robot.task_error(out.q[-1], out.v[-1], command=targets.roll(1, 0))
    assert float(other.min()) > 1e-3


def test_a_members_targets_are_its_own_alone_and_in_a_batch():
    """Member 7's drawn targets are the same alone as beside other members, and a member's
    robots (num_envs) draw different ones."""
    env, _ = build(compose_train_config([*REACH, "learner=lqr", "log.progress=false"]))
    alone, batch = Commands(env.robot, [7], 2), Commands(env.robot, [3, 7, 11], 2)
    for _ in range(3):
        alone.restart(), batch.restart()
        assert torch.equal(alone.values, batch.values[2:4])
        assert not torch.equal(alone.values[0], alone.values[1])


def test_ppo_learns_on_drawn_targets_and_resumes_bit_for_bit():
    """A PPO run on drawn targets (restarted every 0.5 s) resumed from its checkpoint ends as
    the uninterrupted one: states, failures and the targets drawn."""
    over = (*REACH, "learner=ppo", "sim_time=1", "num_envs=2", "learner.rollout_steps=16",
            "learner.minibatch_size=16", "checkpoint_every=50", "starts.mode=uniform",
            "robot.failure.time_limit=0.5")  # fmt: skip
    saved = []
    full = train(train_config(*over), on_checkpoint=lambda c: saved.append(deepcopy(c)))
    resumed = train(train_config(*over), resume=saved[0])
    assert saved[0]["step"] == 50 and resumed.failure_steps == full.failure_steps
    assert torch.equal(full.q, resumed.q) and torch.equal(full.v, resumed.v)
    assert torch.equal(full.env.commands.values, resumed.env.commands.values)
    assert not torch.equal(saved[0]["commands"]["values"], full.env.commands.values)


def test_the_gymnasium_env_draws_a_target_per_episode_from_its_seed():
    """gymnasium.make(..., target_box=...) observes (q, v, target); reset(seed) repeats its
    target, another seed draws another."""
    env = gym.make("pinrl/urdf-v0", erd="ur5", task="reach", target=TARGET, target_box=BOX)
    assert env.observation_space.shape == (15,)
    first = env.reset(seed=4)[0][-3:]
    again = env.reset(seed=4)[0][-3:]
    other = env.reset(seed=5)[0][-3:]
    assert np.array_equal(first, again) and not np.array_equal(first, other)
    assert np.all(np.abs(first - TARGET) <= 0.05)
    obs, reward, terminated, _, _ = env.step(np.zeros(6))
    assert np.array_equal(obs[-3:], other) and np.isfinite(reward) and not terminated


def test_eval_and_export_run_on_drawn_targets(tmp_path):
    """pinrl-train (PPO and its evaluation over test starts with their own targets),
    pinrl-eval and pinrl-export --check (the C policy observes the target too)."""
    run_dir = tmp_path / "reach"
    proc = run(tmp_path, *REACH, "learner=ppo", "num_envs=2", "sim_time=0.5",
               "log.progress=false", "log.figures=false", "eval.samples=16",
               f"hydra.run.dir={run_dir}")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["basin_lqr"] == 1.0 and summary["basin_settled_lqr"] == 1.0
    for tool, args in (
        ("pinrl-eval", ["--samples", "16"]),
        ("pinrl-export", ["--format", "c", "--out", str(tmp_path / "c"), "--check"]),
    ):
        proc = subprocess.run([str(BIN / tool), str(run_dir), *args], capture_output=True,
                              text=True, timeout=300)  # fmt: skip
        assert proc.returncode == 0, proc.stderr
    header = (tmp_path / "c" / "pinrl_policy.h").read_text()
    assert "target_x" in header and "15" in header


BAD = [
    ("[0.05, 0.05]", "3 half-widths"),
    ("[0.05, -0.01, 0.05]", "3 half-widths"),
    ("[0.5, 0.5, 0.5]", "m away"),
]  # fmt: skip


@pytest.mark.parametrize(("box", "expected"), BAD, ids=["length", "negative", "unreachable"])
def test_bad_target_boxes_are_one_line_and_write_nothing(tmp_path, box, expected):
    """A box of the wrong size, a negative half-width or a corner out of reach: one line
    naming robot.target_box, exit 2, nothing written."""
    before = sorted(p.name for p in tmp_path.rglob("*"))
    proc = run(tmp_path, *REACH[:-1], f"robot.target_box={box}", "sim_time=0.5",
               "log.progress=false")  # fmt: skip
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "robot.target_box" in lines[0] and expected in lines[0], lines[0]
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


def test_a_residual_on_the_commanded_lqr_is_refused_by_the_export_in_one_line(tmp_path):
    """The LQR's set point under a command is solved by inverse kinematics, which the C does
    not do: pinrl-export refuses a residual on it in one line and writes nothing."""
    run_dir, out = tmp_path / "run", tmp_path / "c"
    proc = run(
        tmp_path,
        *REACH,
        "learner=ppo",
        "learner.action_offset=lqr",
        "sim_time=0.02",
        "eval.enabled=false",
        "log.progress=false",
        f"hydra.run.dir={run_dir}",
    )
    assert proc.returncode == 0, proc.stderr
    proc = subprocess.run([str(BIN / "pinrl-export"), str(run_dir), "--format", "c", "--out",
                           str(out)], capture_output=True, text=True, timeout=300)  # fmt: skip
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "learner.action_offset" in lines[0] and "a task with commands" in lines[0], lines[0]
    assert not out.exists()

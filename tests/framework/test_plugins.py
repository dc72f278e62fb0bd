"""Third-party plugins: found through entry points, selectable by name, duplicates refused.

The plugin package under tests/plugins/ is pip-installed by conftest.py (``PLUGIN_SITE``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from framework.learner import LEARNERS
from framework.robot import ROBOTS
from tests.conftest import PLUGIN_SITE

TRAIN = [sys.executable, "-c", "from framework.tools.train import main; main()"]


def run_train(tmp_path: Path, *args: str, site: Path = PLUGIN_SITE, run: str = "run"):
    env = {**os.environ, "PYTHONPATH": f"{site}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    cmd = [*TRAIN, *args, "log.progress=false", f"hydra.run.dir={tmp_path / run}"]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tmp_path)


def test_entry_points_register_the_plugin_robot_and_learner_with_their_source():
    assert "double_pendulum" in ROBOTS.names() and "pd_hold" in LEARNERS.names()
    assert ROBOTS.source("double_pendulum") == (
        "entry point pinrl_double_pendulum.robot:DoublePendulum of pinrl-double-pendulum"
    )
    assert ROBOTS.get("double_pendulum").__module__ == "pinrl_double_pendulum.robot"


def test_pinrl_train_selects_and_trains_the_plugin_with_no_file_in_this_repo(tmp_path):
    p = run_train(tmp_path, "robot=double_pendulum", "learner=pd_hold", "~experiment",
                  "sim_time=5")  # fmt: skip
    assert p.returncode == 0, p.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["robot"] == "double_pendulum" and summary["learner"] == "pd_hold"
    assert summary["failures"] == [0]  # the PD law holds it upright from [0.011, 0, 0.001, 0]
    header = (tmp_path / "run" / "metrics.csv").read_text().splitlines()[0]
    assert header.startswith("step,time,member,q_joint1,q_joint2,v_joint1,v_joint2,u_joint1")


def test_plugin_config_fields_are_typed_and_overridable(tmp_path):
    p = run_train(tmp_path, "robot=double_pendulum", "learner=pd_hold", "~experiment",
                  "sim_time=1", "learner.kp=0", "learner.kd=0")  # fmt: skip
    assert p.returncode == 0, p.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["failures"][0] >= 1  # with no torque the upright double pendulum falls
    bad = run_train(tmp_path, "robot=double_pendulum", "learner=pd_hold", "~experiment",
                    "robot.failure_angle=steep", run="bad")  # fmt: skip
    assert bad.returncode == 2
    assert "robot.failure_angle" in bad.stderr and "Traceback" not in bad.stderr
    assert not (tmp_path / "bad").exists()  # refused before anything is written


def test_a_name_registered_twice_is_an_error_naming_both_sources(tmp_path):
    site = tmp_path / "site"
    dist = site / "pinrl_clash-0.1.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: pinrl-clash\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(
        "[pinrl.robots]\npendulum = pinrl_double_pendulum.robot:DoublePendulum\n"
    )
    p = run_train(tmp_path, site=Path(f"{site}{os.pathsep}{PLUGIN_SITE}"))
    assert p.returncode == 2 and "Traceback" not in p.stderr
    line = p.stderr.strip()
    assert line.count("\n") == 0
    assert "robot 'pendulum' is registered twice: by robots.pendulum.Pendulum" in line
    assert "entry point pinrl_double_pendulum.robot:DoublePendulum of pinrl-clash" in line

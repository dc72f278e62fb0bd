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


def test_a_plugin_learner_exports_through_its_own_export_policy(tmp_path):
    """pd_hold lives in tests/plugins/ and defines export_policy (with a C form): pinrl-export
    writes it as C and TorchScript with no exporter table in the framework."""
    import ctypes
    import shutil
    import warnings

    import torch

    from framework.tools import export
    from framework.tools.loaded_run import load_run, member_policy

    p = run_train(tmp_path, "robot=double_pendulum", "learner=pd_hold", "sim_time=0.2",
                  "log.figures=false")  # fmt: skip
    assert p.returncode == 0, p.stderr
    run_dir = tmp_path / "run"
    assert (
        export.main([str(run_dir), "--format", "torchscript", "--out", str(tmp_path / "ts")]) == 0
    )
    policy = member_policy(load_run(run_dir), 0)
    states = torch.randn(50, 4, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # torch.jit is deprecated in 2.13
        scripted = torch.jit.load(str(tmp_path / "ts" / "policy.pt"))
    assert torch.equal(scripted(states), policy(states))
    cc = shutil.which("cc")
    if cc is None:
        return
    out = tmp_path / "c"
    assert export.main([str(run_dir), "--format", "c", "--out", str(out)]) == 0
    build = subprocess.run([cc, "-std=c99", "-Wall", "-Werror", "-shared", "-fPIC", "-o", "lib.so",
                            "pinrl_policy.c"], cwd=out, capture_output=True, text=True)  # fmt: skip
    assert build.returncode == 0, build.stderr
    lib = ctypes.CDLL(str(out / "lib.so"))
    lib.pinrl_policy.restype = None
    got = []
    for row in states.tolist():
        u = (ctypes.c_double * 2)()
        lib.pinrl_policy((ctypes.c_double * 4)(*row), u)
        got.append(list(u))
    assert (torch.tensor(got, dtype=torch.float64) - policy(states)).abs().max() <= 1e-12

"""Faults contained and bad input refused: each case records a row of docs/reliability.md."""

from __future__ import annotations

import json
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from framework import trainer as trainer_module
from framework.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from framework.run_result import log_columns
from framework.trainer import train
from tests.conftest import train_config

PINRL_TRAIN = str(Path(sys.executable).with_name("pinrl-train"))
TIMING = ("wall_time", "env_steps_per_second", "host")


def run(cwd: Path, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [PINRL_TRAIN, "log.progress=false", *args],
        cwd=cwd, capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip


def one_line_error(proc) -> str:
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith("pinrl-train: error: ") and "Traceback" not in proc.stderr
    return lines[0]


# --- numerical faults --------------------------------------------------------------------------


def inject(monkeypatch, where: str, step: int, member: int):
    """Make ``where`` (action or state) of ``member`` NaN at control step ``step``."""
    real_build = trainer_module.build

    def build(cfg):
        env, learner = real_build(cfg)
        calls = {"act": 0, "transition": 0}
        if where == "action":
            act = learner.act

            def bad_act(td):
                td = act(td)
                if calls["act"] == step:
                    td["action"][member] = float("nan")
                calls["act"] += 1
                return td

            learner.act = bad_act
        else:
            transition = env.transition

            def bad_transition(q, v, tau, **kwargs):
                q, v, r, f = transition(q, v, tau, **kwargs)
                if calls["transition"] == step:
                    v = v.clone()
                    v[member] = float("inf")
                calls["transition"] += 1
                return q, v, r, f

            env.transition = bad_transition
        return env, learner

    monkeypatch.setattr(trainer_module, "build", build)


@pytest.mark.parametrize("where", ["action", "state"])
def test_nan_or_inf_ends_the_members_episode_flagged_and_never_reaches_the_weights(
    monkeypatch, reliability, where
):
    inject(monkeypatch, where, step=40, member=1)
    r = train(train_config("sim_time=1", "num_seeds=3", "log.members=3"))
    cols = log_columns(r.env)
    assert r.diverged.tolist() == [0, 1, 0]
    assert r.log[40, 1, cols.index("diverged")] == 1 and r.log[40, 1, cols.index("failure")] == 1
    assert 39 in r.failure_steps[1] or 40 in r.failure_steps[1]
    assert r.log[41, 1, 0].item() == 0.011  # episode ended: re-initialised, not carried on
    assert torch.isfinite(r.learner.critic_weight).all()
    assert torch.isfinite(r.learner.actor_weight).all()
    assert torch.isfinite(r.log[:, :, cols.index("value")]).all()
    reliability(
        f"NaN/inf in {'an action' if where == 'action' else 'a state'} (injected)",
        "member's episode ends with `diverged`, counted in summary.json and metrics.csv; "
        "no NaN in the learner's weights",
        f"diverged per member {r.diverged.tolist()}, weights finite, next state re-initialised",
    )


def test_acceleration_beyond_the_bound_is_a_diverged_transition(reliability):
    r = train(train_config("sim_time=2", "env.max_acceleration=3"))
    cols = log_columns(r.env)
    flagged = int(r.log[:, 0, cols.index("diverged")].sum())
    assert r.diverged[0] == flagged > 0 and r.failures[0] >= flagged
    assert torch.isfinite(r.learner.critic_weight).all()
    assert torch.isfinite(r.learner.actor_weight).all()
    reliability(
        "acceleration beyond `env.max_acceleration` (bound set to 3 rad/s²)",
        "transition flagged `diverged`, episode ends, not learnt from",
        f"{flagged} diverged transitions in 200 steps; weights finite",
    )


# --- checkpoints -------------------------------------------------------------------------------


def comparable(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in TIMING}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("whole")
    proc = run(cwd, "seed=5", "sim_time=60", "checkpoint_every=500", "log.figures=false")
    assert proc.returncode == 0, proc.stderr
    (d,) = (cwd / "outputs" / "pendulum-rbf_actor_critic").iterdir()
    return d


def test_sigkill_then_resume_gives_the_uninterrupted_results(tmp_path, uninterrupted, reliability):
    args = [PINRL_TRAIN, "log.progress=false", "seed=5", "sim_time=60", "checkpoint_every=500",
            "log.figures=false"]  # fmt: skip
    proc = subprocess.Popen(args, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline, killed_at = time.time() + 120, None
    try:
        while time.time() < deadline and proc.poll() is None:
            ckpts = list((tmp_path / "outputs").glob("pendulum-rbf_actor_critic/*/checkpoint.pt"))
            if ckpts:
                step = torch.load(ckpts[0], weights_only=True)["step"]
                if step >= 1500:
                    os.kill(proc.pid, signal.SIGKILL)
                    killed_at = step
                    break
            time.sleep(0.02)
    finally:
        proc.wait(timeout=60)
    assert killed_at is not None, "the run ended before it could be killed"
    (d,) = (tmp_path / "outputs" / "pendulum-rbf_actor_critic").iterdir()
    assert not (d / "summary.json").exists()
    resumed = run(tmp_path, f"resume={d}")
    assert resumed.returncode == 0, resumed.stderr
    assert "resuming" in resumed.stdout
    a = json.loads((uninterrupted / "summary.json").read_text())
    b = json.loads((d / "summary.json").read_text())
    assert comparable(a) == comparable(b)
    assert (uninterrupted / "metrics.csv").read_bytes() == (d / "metrics.csv").read_bytes()
    reliability(
        "SIGKILL mid-training, then `resume=<run dir>`",
        "same summary.json (timing fields aside) and metrics.csv as an uninterrupted run",
        f"killed after the step-{killed_at} checkpoint; summary equal, metrics.csv byte-identical",
    )


def test_truncated_checkpoint_falls_back_to_the_previous_one(tmp_path, reliability):
    save_checkpoint(tmp_path, train(train_config("sim_time=0.5")).final_checkpoint)
    save_checkpoint(tmp_path, train(train_config("sim_time=0.5", "seed=1")).final_checkpoint)
    data = (tmp_path / "checkpoint.pt").read_bytes()
    (tmp_path / "checkpoint.pt").write_bytes(data[: len(data) // 2])
    with pytest.warns(UserWarning, match="checkpoint.pt: unreadable or corrupted checkpoint"):
        payload, path = load_checkpoint(tmp_path)
    assert path.name == "checkpoint.prev.pt" and payload["step"] == 50
    (tmp_path / "checkpoint.prev.pt").write_bytes(b"\x00" * 100)
    with pytest.raises(CheckpointError, match="checkpoint.prev.pt: unreadable or corrupted"):
        load_checkpoint(tmp_path)
    reliability(
        "truncated or corrupted checkpoint",
        "detected with a clear error; the previous checkpoint is used",
        f"warning names checkpoint.pt, {path.name} loaded; both bad: CheckpointError",
    )


class Malicious:
    """Unpickling this runs a shell command (if the loader allowed it)."""

    def __init__(self, sentinel):
        self.sentinel = sentinel

    def __reduce__(self):
        return (os.system, (f"touch {self.sentinel}",))


def test_malicious_pickle_in_a_checkpoint_does_not_run(tmp_path, reliability):
    sentinel = tmp_path / "pwned"
    with open(tmp_path / "checkpoint.pt", "wb") as f:
        pickle.dump({"format": 1, "x": Malicious(sentinel)}, f)
    torch.save({"format": 1, "x": Malicious(sentinel)}, tmp_path / "checkpoint.prev.pt")
    with pytest.raises(CheckpointError, match="unreadable or corrupted"):
        load_checkpoint(tmp_path)
    assert not sentinel.exists()
    reliability(
        "checkpoint holding a crafted pickle that runs a command",
        "`torch.load(weights_only=True)` refuses it; the command never runs",
        "CheckpointError; sentinel file not created",
    )


def test_resume_with_no_usable_checkpoint_is_a_one_line_error(tmp_path, reliability):
    proc = run(tmp_path, "sim_time=0.5", "log.figures=false", "checkpoint_every=10")
    (d,) = (tmp_path / "outputs" / "pendulum-rbf_actor_critic").iterdir()
    (d / "summary.json").unlink()
    for name in ("checkpoint.pt", "checkpoint.prev.pt"):
        (d / name).write_bytes(b"garbage")
    line = one_line_error(run(tmp_path, f"resume={d}"))
    assert "unreadable or corrupted checkpoint" in line and proc.returncode == 0
    reliability("resume= a run whose checkpoints are all corrupted", "exit 2, one line", line)


# --- run directories ---------------------------------------------------------------------------


def test_a_directory_with_results_is_refused_and_left_untouched(tmp_path, reliability):
    assert run(tmp_path, "sim_time=0.2", "log.figures=false").returncode == 0
    (d,) = (tmp_path / "outputs" / "pendulum-rbf_actor_critic").iterdir()
    before = {p: p.stat().st_mtime_ns for p in d.rglob("*")}
    line = one_line_error(run(tmp_path, "sim_time=0.2", f"hydra.run.dir={d}"))
    assert "already holds results; pass resume=" in line
    assert {p: p.stat().st_mtime_ns for p in d.rglob("*")} == before
    resumed = one_line_error(run(tmp_path, f"resume={d}"))
    assert "already finished" in resumed
    reliability("start into a directory that holds results", "refused unless resume= names it",
                line.split(": error: ")[1])  # fmt: skip


def test_a_directory_held_by_a_live_run_is_refused(tmp_path, reliability):
    d = tmp_path / "run"
    d.mkdir()
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (d / ".pinrl.lock").write_text(str(sleeper.pid))
        line = one_line_error(run(tmp_path, "sim_time=0.2", f"hydra.run.dir={d}"))
    finally:
        sleeper.kill()
        sleeper.wait()
    assert f"is in use by process {sleeper.pid}" in line
    reliability("two runs into one directory", "the second is refused",
                line.split(": error: ")[1])  # fmt: skip


# --- robot loading -----------------------------------------------------------------------------

GOOD = (Path(__file__).parents[2] / "robots" / "pendulum.urdf").read_text()


@pytest.mark.parametrize(
    "case,urdf,expected",
    [
        ("missing URDF", None, "no such URDF file"),
        ("malformed URDF", "<robot name='x'><link name='a'>", "malformed URDF"),
        ("missing mesh", GOOD.replace('<sphere radius="0.08"/>', '<mesh filename="ball.stl"/>'),
         "mesh 'ball.stl' not found"),
        ("moving body with zero mass", GOOD.replace('<mass value="1"/>', '<mass value="0"/>'),
         "joint 'pendulum_joint' of model 'pendulum' moves a body with zero mass"),
    ],
)  # fmt: skip
def test_robot_loading_errors_name_the_file_or_joint(tmp_path, reliability, case, urdf, expected):
    path = tmp_path / "robot.urdf"
    if urdf is not None:
        path.write_text(urdf)
    line = one_line_error(run(tmp_path, f"robot.urdf={path}", "sim_time=0.1"))
    assert expected in line and (urdf is None or "robot.urdf" in line or "joint" in line)
    assert not (tmp_path / "outputs").exists()
    reliability(f"robot: {case}", "one-line error naming the file or joint, exit 2",
                line.split(": error: ")[1])  # fmt: skip


def test_resume_refuses_a_changed_record_interval_and_keeps_the_drawing_switches(
    tmp_path, reliability
):
    # item 2 of issue 29: resume accepted any log.* change, and a changed log.stats_every left
    # stats.csv sized by the old interval (5,500 of 12,000 rows zeros)
    proc = run(tmp_path, "num_seeds=2", "sim_time=1", "log.figures=false", "checkpoint_every=50")
    assert proc.returncode == 0, proc.stderr
    (d,) = (tmp_path / "outputs" / "pendulum-rbf_actor_critic").iterdir()
    (d / "summary.json").unlink()  # as a run killed after its last checkpoint
    before = {p: p.stat().st_mtime_ns for p in d.rglob("*")}
    line = one_line_error(run(tmp_path, f"resume={d}", "log.stats_every=5"))
    assert "remove log.stats_every=5" in line and "log.figures" in line
    for change in ("log.members=1", "log.td_gram_every=10"):
        assert f"remove {change}" in one_line_error(run(tmp_path, f"resume={d}", change))
    assert {p: p.stat().st_mtime_ns for p in d.rglob("*")} == before  # nothing touched
    resumed = run(tmp_path, f"resume={d}", "log.lqr_reference=false", "debug=false")
    assert resumed.returncode == 0, resumed.stderr
    rows = (d / "stats.csv").read_text().splitlines()
    assert len(rows) == 1 + 100 // 10  # header and one row per 10 steps, as the run began
    reliability("resume with a changed `log.stats_every` (or log.members, log.td_gram_every)",
                "refused, one line; log.figures, lqr_reference, progress, backend, "
                "scalars_every and debug may change", line.split(": error: ")[1])  # fmt: skip

"""pinrl-train end to end in a subprocess: outputs of a smoke run, and bad input refused."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from framework.learner import LEARNERS
from framework.robot import ROBOTS

PINRL_TRAIN = str(Path(sys.executable).with_name("pinrl-train"))
SUMMARY_FIELDS = {
    "robot": str, "learner": str, "experiment": (str, type(None)), "seed": int, "num_seeds": int,
    "sim_time": float, "steps": int, "failures": list, "last_failure_time": list,
    "success_rate": float, "final_value": list, "wall_time": float,
    "env_steps_per_second": float,
}  # fmt: skip
EXPERIMENTS = sorted(
    p.stem for p in (Path(__file__).parents[2] / "conf" / "experiment").glob("*.yaml")
)
FIGURES = ["fig4_states", "fig5_value", "fig6_control", "fig7_td_error", "fig8_noise_std"]


def run(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [PINRL_TRAIN, *args], cwd=cwd, capture_output=True, text=True, timeout=300
    )


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("smoke")
    proc = run(cwd, "sim_time=2", "log.progress=false")
    assert proc.returncode == 0, proc.stderr
    (run_dir,) = (cwd / "outputs" / "pendulum-rbf_actor_critic").iterdir()
    return run_dir


def test_smoke_run_writes_every_summary_field(smoke):
    s = json.loads((smoke / "summary.json").read_text())
    for key, typ in SUMMARY_FIELDS.items():
        assert isinstance(s[key], typ), key
    assert (s["robot"], s["learner"], s["experiment"]) == (
        "pendulum", "rbf_actor_critic", None,
    )  # fmt: skip
    assert s["steps"] == 200 and s["sim_time"] == 2.0 and s["num_seeds"] == 1
    assert len(s["failures"]) == len(s["last_failure_time"]) == len(s["final_value"]) == 1
    assert s["failures"][0] >= 0 and 0.0 <= s["success_rate"] <= 1.0
    last = s["last_failure_time"][0]
    assert last is None or 0 < last <= 2.0
    assert s["success_rate"] == (1.0 if last is None or last < 1.0 else 0.0)
    assert s["env_steps_per_second"] == pytest.approx(200 / s["wall_time"])


def test_smoke_run_writes_metrics_figures_checkpoint_and_hydra_dir(smoke):
    with open(smoke / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 200
    assert list(rows[0]) == [
        "step", "time", "member", "x", "x_dot", "u", "value", "td_error", "noise_std", "failure",
        "diverged",
    ]  # fmt: skip
    assert float(rows[0]["x"]) == 0.011 and float(rows[1]["time"]) == 0.01
    s = json.loads((smoke / "summary.json").read_text())
    assert sum(int(r["failure"]) for r in rows) == s["failures"][0]
    for name in FIGURES + ["overview"]:
        png = smoke / "figures" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    ckpt = torch.load(smoke / "checkpoint.pt", weights_only=True)
    assert set(ckpt) >= {"learner", "config", "torch_rng_state", "step", "state"}
    assert ckpt["learner"]["critic_weight"].shape == (1, 100)  # w per basis function
    assert ckpt["learner"]["actor_weight"].shape == (1, 100, 1)  # w_a per basis function
    assert "sim_time: 2.0" in ckpt["config"]
    assert (smoke / ".hydra" / "config.yaml").exists()
    assert not list(smoke.glob(".*.tmp"))


@pytest.mark.parametrize(
    "override,expected",
    [
        ("robot=unicycle", f"robot='unicycle' is unknown; available: {', '.join(ROBOTS.names())}"),
        ("learner=sarsa", f"learner='sarsa' is unknown; available: {', '.join(LEARNERS.names())}"),
        ("env.dt=-0.01", "env.dt=-0.01 is invalid; allowed: a finite number of seconds > 0"),
        ("env.dt=0", "env.dt=0.0 is invalid"),
        ("learner.critic_lr=0", "learner.critic_lr=0.0 is invalid; allowed: a finite number > 0"),
        ("learner.actor_lr=-1", "learner.actor_lr=-1.0 is invalid"),
        ("num_seeds=abc", "num_seeds='abc' is invalid; allowed: a value of type Integer"),
        ("learner.gammma=0.9", "learner.gammma is not a config field; fields of learner: "),
        ("+learner.bar=2", "learner.bar=2 is invalid; allowed: a known key of learner: "),
        ("env.integrator=midpoint", "env.integrator='midpoint' is invalid; allowed: euler, rk4"),
        ("num_seeds=0", "num_seeds=0 is invalid; allowed: an integer ≥ 1"),
        ("env.dt=inf", "env.dt=inf is invalid; allowed: a finite number of seconds > 0"),
        ("env.dt=nan", "env.dt=nan is invalid"),
        ("sim_time=-5", "sim_time=-5.0 is invalid; allowed: a finite number of seconds > 0"),
        ("learner.gamma=1.0", "learner.gamma=1.0 is invalid; allowed: 0 < gamma < 1"),
        ("learner.u_max=0", "learner.u_max=0.0 is invalid; allowed: a finite number > 0"),
        ("learner.rbf.num_centres=[1,10]", "learner.rbf.num_centres=[1, 10] is invalid"),
        ("experiment=nope", f"'nope' is unknown; available: {', '.join(EXPERIMENTS)}"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(
    tmp_path, override, expected, reliability
):
    proc = run(tmp_path, "sim_time=1", override)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("pinrl-train: error: ") and expected in lines[0]
    assert "Traceback" not in proc.stderr + proc.stdout
    assert not (tmp_path / "outputs").exists()
    reliability(f"`pinrl-train {override}`", "exit 2, one line naming field and allowed values, "
                "no output directory", f"exit {proc.returncode}: {lines[0]}")  # fmt: skip


@pytest.mark.parametrize(
    "overrides,expected",
    [
        (["experiment=pendulum_swingup", "learner.tau=0"],
         "learner.tau=0.0 is invalid; allowed: 0 < value ≤ 1"),
        (["experiment=pendulum_swingup", "learner.buffer_size=100"],
         "learner.buffer_size=100 is invalid; allowed: an integer ≥ learner.batch_size = 256"),
        (["experiment=pendulum_swingup", "learner.replay_ratio=0"],
         "learner.replay_ratio=0.0 is invalid; allowed: a finite number > 0"),
        (["experiment=pendulum_swingup", "learner.gamma=1.0"],
         "learner.gamma=1.0 is invalid; allowed: 0 < value < 1"),
        (["experiment=pendulum_swingup", "robot.task=run"],
         "robot.task='run' is invalid; allowed: a task of pendulum: balance, swingup"),
        (["experiment=pendulum_swingup", "robot.swingup.reference_law=pid"],
         "robot.swingup.reference_law='pid' is invalid; allowed: passive, total"),
        (["~experiment", "learner=reference"], "robot.task='balance' is invalid; allowed: swingup"),
        (["~experiment", "robot.task=swingup", "learner=lqr"],
         "learner='lqr' is invalid; allowed: another learner for robot.task='swingup'"),
    ],
)  # fmt: skip
def test_bad_swingup_and_sac_input_exits_2_with_one_line_and_writes_nothing(
    tmp_path, overrides, expected, reliability
):
    assert_refused(tmp_path, overrides, expected, reliability)


def assert_refused(tmp_path: Path, args: list[str], expected: str, reliability) -> None:
    """``pinrl-train sim_time=1 *args`` exits 2 with one line holding ``expected`` and writes no
    output directory; recorded as a row of the reliability table."""
    proc = run(tmp_path, "sim_time=1", *args)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith("pinrl-train: error: ") and expected in lines[0], lines[0]
    assert not (tmp_path / "outputs").exists()
    reliability(f"`pinrl-train {' '.join(args)}`", "exit 2, one line naming the field and the "
                "allowed values, no output directory", f"exit 2: {lines[0]}")  # fmt: skip


@pytest.mark.parametrize(
    "override,expected",
    [
        ("robot.joints=[leg_left_3_joint,leg_left_9_joint]",
         "robot.joints: 'leg_left_9_joint' is not a joint of talos; its joints: root_joint, "),
        ("robot.source_robot=talosx",
         "robot.source_robot='talosx': not an example-robot-data robot; e.g. talos"),
    ],
)  # fmt: skip
def test_bad_reduced_chain_exits_2_naming_the_joint(tmp_path, override, expected, reliability):
    proc = run(tmp_path, "robot=leg_swing", "learner=lqr", "~experiment", "sim_time=1", override)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith("pinrl-train: error: ") and expected in lines[0]
    assert not (tmp_path / "outputs").exists()
    reliability(f"`pinrl-train robot=leg_swing {override}`", "exit 2, one line naming the field "
                "and the joint or robot, no output directory", f"exit 2: {lines[0]}")  # fmt: skip


def test_bad_value_in_a_sweep_is_refused_before_any_job_runs(tmp_path):
    proc = run(tmp_path, "-m", "learner.gamma=0.8,1.2", "sim_time=1")
    assert proc.returncode == 2
    assert "learner.gamma=1.2 is invalid; allowed: 0 < gamma < 1" in proc.stderr
    assert not (tmp_path / "outputs").exists()


def test_debug_true_shows_the_traceback(tmp_path):
    proc = run(tmp_path, "env.dt=-1", "debug=true")
    assert proc.returncode != 0 and "Traceback" in proc.stderr and "env.dt=-1.0" in proc.stderr


def test_stability_bound_warning_names_field_and_bound(tmp_path):
    proc = run(
        tmp_path, "learner.critic_lr=0.7", "sim_time=0.1", "log.progress=false", "log.figures=false"
    )
    assert proc.returncode == 0, proc.stderr
    assert "learner.critic_lr=0.7 ≥ 2/(1+gamma)^2 = 0.6173" in proc.stderr


def test_any_robot_and_learner_compose_with_no_experiment():
    """The defaults are the robot's and learner's own: no preset has to be removed first."""
    from framework.trainer import train
    from tests.conftest import train_config

    r = train(train_config("learner=lqr", "sim_time=5", "log.members=1"))
    assert r.cfg.learner.name == "lqr" and r.failures.tolist() == [0]  # it balances
    cfg = train_config("robot=leg_swing", "learner=mlp_actor_critic")
    assert (cfg.robot.name, cfg.learner.name) == ("leg_swing", "mlp_actor_critic")


@pytest.mark.parametrize("section,overrides", [
    ("learner", ["learner=rbf_actor_critic"]),
    *[("learner", [f"learner={n}", "robot=leg_balance"]) for n in ("mlp_actor_critic", "ppo")],
    ("learner", ["learner=lqr", "robot=leg_balance"]),
    *[("robot", [f"robot={n}", "learner=lqr"]) for n in ("pendulum", "leg_swing", "leg_balance")],
    *[(s, []) for s in ("env", "log", "eval", "starts", "pushes", "run")],
])  # fmt: skip
def test_help_fields_lists_every_field_with_its_value_and_docstring(section, overrides):
    import dataclasses

    from framework.config import compose_train_config
    from framework.tools.fields import help_fields

    text = help_fields([section, *overrides])
    cfg = compose_train_config(overrides)
    node = cfg if section == "run" else getattr(cfg, section)
    prefix = "" if section == "run" else f"{section}."
    for f in dataclasses.fields(node):
        value = getattr(node, f.name)
        if section == "run" and dataclasses.is_dataclass(value):
            continue
        assert f"\n{prefix}{f.name}: " in f"\n{text}" and f"= {value!r}\n" in f"{text}\n", f.name
    assert "(no docstring)" not in text


def test_help_fields_shows_a_presets_values_and_refuses_an_unknown_section(tmp_path):
    p = run(tmp_path, "--help-fields", "learner", "experiment=leg_balance")
    assert p.returncode == 0, p.stderr
    assert "learner=ppo (learners.ppo_config.PPOConfig)" in p.stdout
    assert "learner.explore_until: float = 0.5\n" in p.stdout  # the preset's, not the default
    bad = run(tmp_path, "--help-fields", "hydra")
    assert bad.returncode == 2 and bad.stdout == ""
    assert bad.stderr == ("pinrl-train: error: --help-fields 'hydra' is unknown; allowed: robot, "
                          "learner, env, log, eval, starts, pushes, run\n")  # fmt: skip
    assert not (tmp_path / "outputs").exists()


def test_a_launcher_without_its_plugin_names_the_extra(monkeypatch):
    from framework.tools import train
    from framework.tools.cli import UsageError

    train.check_launcher(["-m", "hydra/launcher=local_parallel"])  # installed: accepted
    monkeypatch.setitem(train.LAUNCHER_PLUGINS, "local_parallel", "hydra_absent_launcher")
    with pytest.raises(UsageError, match=r"needs Hydra's hydra-absent-launcher plugin; allowed: "
                                         r"pip install 'pinrl\[launchers\]'"):  # fmt: skip
        train.check_launcher(["-m", "hydra/launcher=local_parallel"])


def test_the_default_run_says_what_its_zeros_mean(tmp_path):
    """After the paper's experiment pinrl-train says it is the paper's protocol (about 10 % of
    seeds balance) and names a preset that balances; after another run it does not."""
    from framework.tools.train import PAPER_NOTE

    common = ("sim_time=0.5", "log.progress=false", "log.figures=false", "eval.enabled=false")
    paper = run(tmp_path, *common)
    other = run(tmp_path, "experiment=lqr_pendulum", *common)
    assert paper.returncode == other.returncode == 0, paper.stderr + other.stderr
    assert paper.stdout.strip().splitlines()[-1] == PAPER_NOTE
    assert "10 %" in PAPER_NOTE and "experiment=pendulum_ppo" in PAPER_NOTE
    assert "note:" not in other.stdout

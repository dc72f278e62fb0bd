"""Multirun sweeps: sweep_summary.csv/png from the job dirs, for each launcher; launcher presets."""

from __future__ import annotations

import csv
import json
import statistics
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_module

from framework.config import register_configs
from framework.tools.sweep import collect, write_sweep_summary

PINRL_TRAIN = str(Path(sys.executable).with_name("pinrl-train"))
SWEEP = ["learner.gamma=0.7,0.8", "sim_time=1", "log.figures=false", "log.progress=false"]
COLUMNS = [
    "job", "learner.gamma", "sim_time", "log.figures", "log.progress", "status", "success_rate",
    "failures_median", "final_value_median", "num_seeds", "wall_time", "run_dir",
]  # fmt: skip
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [PINRL_TRAIN, "-m", *args], cwd=cwd, capture_output=True, text=True, timeout=300
    )


def read_rows(sweep_dir: Path) -> tuple[list[str], list[dict[str, str]]]:
    with open(sweep_dir / "sweep_summary.csv") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames), list(reader)


def check_sweep(sweep_dir: Path, failed: frozenset[int] = frozenset()) -> list[dict[str, str]]:
    """sweep_summary.csv has one row per job of SWEEP, with the values of its summary.json."""
    columns, rows = read_rows(sweep_dir)
    assert columns == COLUMNS
    assert [r["job"] for r in rows] == ["0", "1"]
    assert [r["learner.gamma"] for r in rows] == ["0.7", "0.8"]
    assert {r["sim_time"] for r in rows} == {"1"}
    for r in rows:
        assert r["run_dir"] == r["job"]
        if int(r["job"]) in failed:
            assert r["status"] == "failed"
            assert not (sweep_dir / r["job"] / "summary.json").exists()
            assert r["success_rate"] == r["failures_median"] == r["wall_time"] == ""
            continue
        s = json.loads((sweep_dir / r["job"] / "summary.json").read_text())
        assert r["status"] == "ok"
        assert float(r["success_rate"]) == s["success_rate"]
        assert float(r["failures_median"]) == statistics.median(s["failures"])
        assert float(r["final_value_median"]) == statistics.median(s["final_value"])
        assert int(r["num_seeds"]) == s["num_seeds"] == 1
        assert float(r["wall_time"]) == s["wall_time"]
    assert (sweep_dir / "sweep_summary.png").read_bytes()[:8] == PNG_MAGIC
    assert not list(sweep_dir.glob(".*.tmp"))
    return rows


def test_multirun_writes_sweep_summary_into_the_default_sweep_dir(tmp_path):
    proc = run(tmp_path, *SWEEP)
    assert proc.returncode == 0, proc.stderr
    (sweep_dir,) = (tmp_path / "outputs" / "multirun").iterdir()
    check_sweep(sweep_dir)
    assert "sweep summary: 2 jobs, 0 failed" in proc.stdout


@pytest.mark.parametrize("launcher", ["local_parallel", "submitit_local"])
def test_sweep_summary_with_jobs_in_other_processes(tmp_path, launcher):
    proc = run(tmp_path, f"hydra/launcher={launcher}", "hydra.sweep.dir=sweep", *SWEEP)
    assert proc.returncode == 0, proc.stderr
    check_sweep(tmp_path / "sweep")
    if launcher == "submitit_local":
        assert (tmp_path / "sweep" / ".submitit").is_dir()


def test_failed_job_is_listed_and_the_multirun_exits_nonzero(tmp_path, reliability):
    (tmp_path / "sweep" / "1" / "metrics.csv").mkdir(parents=True)  # job 1 cannot write it
    proc = run(tmp_path, "hydra.sweep.dir=sweep", *SWEEP)
    assert proc.returncode != 0
    check_sweep(tmp_path / "sweep", failed=frozenset({1}))
    assert "sweep summary: 2 jobs, 1 failed" in proc.stdout
    reliability(
        "multirun with one failing job",
        "the other jobs run; the sweep summary lists it as failed; non-zero exit",
        f"exit {proc.returncode}; sweep_summary.csv: job 0 ok, job 1 failed",
    )


def write_job(sweep_dir: Path, num: int, overrides: list[str], summary: dict | None) -> None:
    job_dir = sweep_dir / str(num)
    (job_dir / ".hydra").mkdir(parents=True)
    (job_dir / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))
    (job_dir / ".hydra" / "hydra.yaml").write_text(f"hydra:\n  job:\n    num: {num}\n")
    if summary is not None:
        (job_dir / "summary.json").write_text(json.dumps(summary))


def test_collect_reads_overrides_and_outcomes_of_hand_made_job_dirs(tmp_path):
    done = {"success_rate": 0.5, "failures": [4, 0, 7, 1], "final_value": [1.0, 5.0, 2.0, 4.0],
            "num_seeds": 4, "wall_time": 2.5}  # fmt: skip
    write_job(tmp_path, 0, ["learner.gamma=0.7", "num_seeds=4", "robot=pendulum"], done)
    write_job(tmp_path, 1, ["learner.gamma=0.9", "num_seeds=4", "robot=pendulum"], None)
    write_job(tmp_path, 10, ["learner.gamma=0.8", "num_seeds=4", "robot=pendulum"], done)
    (tmp_path / ".submitit").mkdir()
    rows, keys = collect(tmp_path)
    assert keys == ["learner.gamma", "num_seeds", "robot"]
    assert [(r["job"], r["learner.gamma"], r["status"]) for r in rows] == [
        (0, "0.7", "ok"), (1, "0.9", "failed"), (10, "0.8", "ok"),
    ]  # fmt: skip
    assert rows[0]["failures_median"] == 2.5 and rows[0]["final_value_median"] == 3.0
    assert rows[0]["num_seeds"] == 4 and rows[1]["num_seeds"] == "4"  # the failed job's override
    assert rows[1]["success_rate"] is None and rows[1]["run_dir"] == "1"

    write_sweep_summary(tmp_path)
    columns, csv_rows = read_rows(tmp_path)
    assert columns == [
        "job", "learner.gamma", "robot", "status", "success_rate", "failures_median",
        "final_value_median", "num_seeds", "wall_time", "run_dir",
    ]  # fmt: skip
    assert [r["status"] for r in csv_rows] == ["ok", "failed", "ok"]
    assert csv_rows[1]["success_rate"] == "" and csv_rows[2]["wall_time"] == "2.5"
    assert (tmp_path / "sweep_summary.png").read_bytes()[:8] == PNG_MAGIC


@pytest.mark.parametrize(
    "launcher,target,fields",
    [
        ("local_parallel", "JoblibLauncher", {"n_jobs": 2}),
        ("slurm", "SlurmLauncher", {"timeout_min": 30, "cpus_per_task": 2, "mem_gb": 4,
                                    "partition": None, "array_parallelism": 64}),
        ("submitit_local", "LocalLauncher", {}),
    ],
)  # fmt: skip
def test_launcher_presets_compose(launcher, target, fields):
    register_configs()
    with initialize_config_module(config_module="conf", version_base="1.3"):
        cfg = compose("config", [f"hydra/launcher={launcher}"], return_hydra_config=True)
    assert cfg.hydra.launcher._target_.endswith(f".{target}")
    assert {k: cfg.hydra.launcher[k] for k in fields} == fields
    assert cfg.hydra.callbacks.sweep_summary._target_ == "framework.tools.sweep.SweepSummary"


def test_a_sweep_whose_jobs_share_members_is_refused_before_its_first_job(tmp_path, reliability):
    # item 1 of issue 29: docs/guides/running.md's `seed=0,1 num_seeds=20` ran 19 of 20 members
    # twice, and the sweep summary pooled them as independent
    proc = run(tmp_path, "seed=0,1", "num_seeds=2", *SWEEP[1:])
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr
    assert "share member seeds 1" in lines[0] and "e.g. seed=0,2" in lines[0]
    assert not (tmp_path / "multirun").exists() and not (tmp_path / "outputs").exists()
    reliability(
        "`-m seed=0,1 num_seeds=2`: jobs sharing member seeds",
        "refused before the first job: exit 2, one line",
        lines[0].split(": error: ")[1],
    )
    # spaced num_seeds apart, or sharing seeds across another swept key: allowed
    from framework.tools.train import precheck

    precheck(["-m", "seed=0,2", "num_seeds=2", "sim_time=1"])
    precheck(["-m", "learner.gamma=0.7,0.8", "seed=0", "num_seeds=2", "sim_time=1"])


def test_the_sweep_summary_refuses_jobs_that_share_members(tmp_path, reliability):
    done = {"success_rate": 1.0, "failures": [0, 0], "final_value": [1.0, 2.0], "num_seeds": 2,
            "wall_time": 1.0}  # fmt: skip
    for job, gamma in enumerate((0.7, 0.8)):
        write_job(tmp_path, job, [f"learner.gamma={gamma}", "seed=0", "num_seeds=2"],
                  {**done, "seeds": [0, 1]})  # fmt: skip
    write_sweep_summary(tmp_path)  # another γ, the same seeds: a paired comparison
    (tmp_path / "sweep_summary.csv").unlink(), (tmp_path / "sweep_summary.png").unlink()
    write_job(tmp_path, 2, ["learner.gamma=0.8", "seed=1", "num_seeds=2"],
              {**done, "seeds": [1, 2]})  # fmt: skip
    proc = subprocess.run([sys.executable, "-m", "framework.tools.sweep", str(tmp_path)],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr
    assert "jobs 1 and 2" in lines[0] and "share member seeds 1" in lines[0]
    assert not (tmp_path / "sweep_summary.csv").exists()  # nothing written
    reliability("sweep summary over jobs that share member seeds", "refused: exit 2, one line, "
                "nothing written", lines[0].split(": error: ")[1])  # fmt: skip

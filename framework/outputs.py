"""A run directory: summary.json, metrics.csv, figures/, checkpoint.pt (Hydra adds .hydra/).

Every file is written to a temporary name and renamed into place; summary.json is
written last, so a directory with a summary.json is a complete run.
"""

from __future__ import annotations

import json
import platform
from pathlib import Path

import numpy as np
import torch

from framework.atomic import atomic_write
from framework.checkpoint import save_checkpoint
from framework.run_result import STAT_QUANTILES, STAT_SIGNALS, RunResult, log_columns


def quantiles(values: list[float], prefix: str) -> dict:
    """``{prefix}_median``, ``{prefix}_q10`` and ``{prefix}_q90`` of a per-member list."""
    t = torch.tensor(values, dtype=torch.float64)
    q = torch.quantile(t, torch.tensor([0.5, 0.1, 0.9], dtype=torch.float64)).tolist()
    return {f"{prefix}_median": q[0], f"{prefix}_q10": q[1], f"{prefix}_q90": q[2]}


def td_gram_condition(result: RunResult) -> dict:
    """Condition number of E[ψψᵀ], ψ = φ(x) − γφ(x'), on the visited basis, if recorded."""
    m = result.td_moments
    if m is None:
        return {}
    gamma = result.learner.gamma
    return {
        "td_gram_condition": m.visited_condition(gamma),
        "td_gram_relative_condition": m.relative_condition(gamma),
        "td_gram_visited_dimension": m.visited_dimension(),
    }


def task_summary(result: RunResult) -> dict:
    """The robot's task error over the last 5 s per member, and who met its tolerance."""
    err = result.final_task_error
    if err is None:
        return {}
    out = {"final_task_error": err.tolist(), **quantiles(err.tolist(), "final_task_error")}
    tol = result.env.robot.task_tolerance
    if tol is not None:
        met = [e <= tol for e in err.tolist()]
        out.update(task_tolerance=tol, task_met=met, task_met_rate=sum(met) / len(met))
    return out


def contact_summary(result: RunResult) -> dict:
    """Contact robots: each member's contact solves that stopped short of the tolerance."""
    missed = result.contact_unconverged
    if missed is None:
        return {}
    return {"contact_unconverged": missed.tolist(), "contact_unconverged_total": int(missed.sum())}


SUCCESS_RULE = (
    "a member succeeds if none of its num_envs robots fails in the last half of the run's "
    "control steps (a failure at step k, of x_{k+1}, counts if 2(k + 1) >= steps), acting as the "
    "learner acted there (sampled actions while it explores; its mean action after "
    "learner.explore_until); failures, diverged and final_value count over its num_envs robots"
)
"""summary.json's ``success_rule``: what ``success`` and the per-member counts mean."""


def summarize(result: RunResult, meta: dict, extra: dict | None = None) -> dict:
    """summary.json's content: per-member outcomes and run-level rates, then ``extra`` (e.g. the
    evaluation's fields)."""
    cfg, dt = result.cfg, result.env.dt
    last, success = result.last_failure_time(), result.success()
    return {
        **meta,
        "seed": cfg.seed,
        "num_seeds": cfg.num_seeds,
        "num_envs": cfg.num_envs,
        "seeds": [cfg.seed + i for i in range(cfg.num_seeds)],
        "sim_time": cfg.sim_time,
        "dt": dt,
        "steps": cfg.steps,
        "failures": result.failures.tolist(),
        "diverged": result.diverged.tolist(),
        "diverged_total": int(result.diverged.sum()),
        **contact_summary(result),
        "last_failure_time": last,
        "success": success,
        "success_rate": sum(success) / len(success),
        "success_rule": SUCCESS_RULE,
        **quantiles(result.failures.tolist(), "failures"),
        "final_value": result.final_value.tolist(),
        **quantiles(result.final_value.tolist(), "final_value"),
        "v_max": result.learner.v_max,
        **task_summary(result),
        **td_gram_condition(result),
        **(extra or {}),
        "wall_time": result.wall_time,
        "env_steps_per_second": cfg.steps * cfg.num_seeds * cfg.num_envs / result.wall_time,
        "metrics_members": result.log.shape[1],
        "host": {"machine": platform.machine(), "torch_threads": torch.get_num_threads()},
    }


def write_metrics(result: RunResult, path: Path) -> None:
    """metrics.csv: one row per control step and logged member."""
    steps, m, _ = result.log.shape
    k = np.repeat(np.arange(steps), m)
    member = np.tile(np.arange(m), steps)
    data = np.column_stack(
        (k, k * result.env.dt, member, result.log.reshape(steps * m, -1).numpy())
    )
    cols = ["step", "time", "member", *log_columns(result.env)]
    fmt = ["%d", "%.4f", "%d"] + ["%.10g"] * (len(cols) - 5) + ["%d", "%d"]

    def write(tmp):
        np.savetxt(tmp, data, delimiter=",", header=",".join(cols), comments="", fmt=fmt)

    atomic_write(path, write)


def write_stats(result: RunResult, path: Path) -> None:
    """stats.csv: every ``log.stats_every`` steps, the 10/50/90 % quantiles over all members."""
    every = result.cfg.log.stats_every
    s = result.stats.numpy()
    t = np.arange(len(s)) * every * result.env.dt
    cols = ["time"] + [f"{sig}_q{round(100 * q)}" for sig in STAT_SIGNALS for q in STAT_QUANTILES]
    data = np.column_stack((t, s.reshape(len(s), -1)))

    def write(tmp):
        np.savetxt(tmp, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")

    atomic_write(path, write)


def write_run(result: RunResult, run_dir: Path, meta: dict, extra: dict | None = None,
              reference=None) -> dict:  # fmt: skip
    """Write every output of a finished run into ``run_dir``; returns the summary (with
    ``extra`` fields added). ``reference``: a trace drawn dashed in the figures (pinrl-train
    passes the LQR's, :func:`framework.control.reference.lqr_reference`)."""
    from framework import plots  # matplotlib import only when writing

    run_dir.mkdir(parents=True, exist_ok=True)
    write_metrics(result, run_dir / "metrics.csv")
    if result.stats is not None:
        write_stats(result, run_dir / "stats.csv")
    if result.cfg.log.figures:
        plots.paper_figures(result, run_dir / "figures", reference)
        if result.stats is not None:
            plots.seed_statistics(result, run_dir / "figures")
    save_checkpoint(run_dir, result.final_checkpoint)
    summary = summarize(result, meta, extra)
    atomic_write(
        run_dir / "summary.json", lambda tmp: tmp.write_text(json.dumps(summary, indent=2) + "\n")
    )
    return summary

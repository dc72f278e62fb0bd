"""The paper's figures 4–8 (states, value, control, TD error, noise std) from a run's record."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from framework.atomic import atomic_write  # noqa: E402
from framework.run_result import STAT_SIGNALS, RunResult, log_columns  # noqa: E402

# (file name, title, columns to draw, y label) — the paper's Figures 4–8
PAPER_FIGURES = [
    ("fig4_states", "Fig. 4: states", "states", "state"),
    ("fig5_value", "Fig. 5: estimated value function V̂", ["value"], "V̂"),
    ("fig6_control", "Fig. 6: control", "actions", "torque u (N·m)"),
    ("fig7_td_error", "Fig. 7: TD error δ", ["td_error"], "δ"),
    ("fig8_noise_std", "Fig. 8: noise standard deviation σ", ["noise_std"], "σ"),
]


LEGEND_ROWS = 6
"""Entries in one column of a panel's legend (more make more columns)."""


def _columns(result: RunResult, spec) -> list[str]:
    robot = result.env.robot
    if spec == "states":
        return robot.state_names()
    if spec == "actions":
        return robot.action_names()
    if spec == "sensors":
        return robot.sensor_names()
    return spec


def _draw(ax, result: RunResult, names: list[str], member: int = 0, reference=None) -> None:
    cols = log_columns(result.env)
    t = np.arange(result.log.shape[0]) * result.env.dt
    for name in names:
        ax.plot(t, result.log[:, member, cols.index(name)].numpy(), lw=0.8, label=name)
    robot = result.env.robot
    ref_cols = {n: ("obs", i) for i, n in enumerate(robot.state_names())}
    ref_cols.update({n: ("u", i) for i, n in enumerate(robot.action_names())})
    drawn = [n for n in names if n in ref_cols] if reference is not None else []
    for k, name in enumerate(drawn):  # all dashed black: one legend entry for them
        which, i = ref_cols[name]
        ax.plot(t, getattr(reference, which)[: len(t), i], "k--", lw=0.7, alpha=0.6,
                label="LQR reference" if k == 0 else None)  # fmt: skip
    for k in result.failure_steps[member]:
        ax.axvline((k + 1) * result.env.dt, color="red", lw=0.4, alpha=0.4)
    ax.set_xlabel("time (s)")
    ax.grid(alpha=0.3)
    if len(names) > 1:  # up to LEGEND_ROWS entries a column: a 6-joint arm's 24 fit beside
        labels = len(ax.get_legend_handles_labels()[1])
        ax.legend(loc="upper right", fontsize=7, ncol=-(-labels // LEGEND_ROWS))


def _save(fig, path: Path) -> None:
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


def paper_figures(result: RunResult, out_dir: Path, reference=None) -> list[Path]:
    """One PNG per paper figure for batch member 0, plus ``overview.png`` with all five;
    ``reference`` (a :class:`~framework.control.reference.Reference`) is drawn dashed."""
    out_dir.mkdir(parents=True, exist_ok=True)
    if result.log.shape[1] == 0:
        return []
    paths = []
    caption = f"seed {result.cfg.seed}; red lines: failures ({len(result.failure_steps[0])})"
    if reference is not None:
        caption += "; dashed: LQR reference"
    for fname, title, spec, ylabel in PAPER_FIGURES:
        fig, ax = plt.subplots(figsize=(7, 3))
        _draw(ax, result, _columns(result, spec), reference=reference)
        ax.set_title(f"{title} — {caption}", fontsize=9)
        ax.set_ylabel(ylabel)
        fig.tight_layout()
        paths.append(out_dir / f"{fname}.png")
        _save(fig, paths[-1])
    fig, axes = plt.subplots(len(PAPER_FIGURES), 1, figsize=(8, 11), sharex=True)
    for ax, (_, title, spec, ylabel) in zip(axes, PAPER_FIGURES):
        _draw(ax, result, _columns(result, spec), reference=reference)
        ax.set_title(title, fontsize=9)
        ax.set_ylabel(ylabel)
    fig.suptitle(f"{result.cfg.robot.name} / {result.cfg.learner.name} — {caption}", fontsize=10)
    fig.tight_layout()
    paths.append(out_dir / "overview.png")
    _save(fig, paths[-1])
    if result.env.sensor_names:
        paths.append(sensor_figure(result, out_dir / "fig9_sensors.png", caption))
    learning = learning_figure(result, out_dir / "fig10_learning.png")
    return paths + ([learning] if learning else [])


def sensor_figure(result: RunResult, path: Path, caption: str = "") -> Path:
    """``fig9_sensors.png``: one panel per sensor output (CoM, ZMP, ...) of batch member 0."""
    names = result.env.sensor_names
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 1.9 * len(names) + 0.6), sharex=True)
    for ax, name in zip(np.atleast_1d(axes), names):
        _draw(ax, result, [name])
        ax.set_ylabel(name)
        if ax is not np.atleast_1d(axes)[-1]:
            ax.set_xlabel("")
    fig.suptitle(f"sensors — {caption}", fontsize=9)
    fig.tight_layout()
    _save(fig, path)
    return path


def learning_figure(result: RunResult, path: Path) -> Path | None:
    """``fig10_learning.png``: the learner's per-update signals (``Learner.learning_curves``:
    PPO's reward, return and losses) of member 0, and the median over members; None if none."""
    curves = result.learner.learning_curves()
    names = [n for n in curves if n != "step"]
    if not names:
        return None
    t = curves["step"][:, 0].numpy() * result.env.dt
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 1.7 * len(names) + 0.6), sharex=True)
    for ax, name in zip(np.atleast_1d(axes), names):
        y = curves[name].numpy()
        ax.plot(t, y[:, 0], lw=0.8, label=f"seed {result.cfg.seed}")
        if y.shape[1] > 1:
            ax.plot(t, np.median(y, axis=1), lw=0.8, ls="--", label=f"median of {y.shape[1]}")
        ax.set_ylabel(name.replace("_", " "), fontsize=8)
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=7)
    np.atleast_1d(axes)[-1].set_xlabel("time (s)")
    fig.suptitle(f"{result.cfg.learner.name}: one point per learning update", fontsize=9)
    fig.tight_layout()
    _save(fig, path)
    return path


STAT_LABELS = {
    "value": "V̂",
    "abs_q": "|x| (‖q‖)",
    "u": "u",
    "td_error": "δ",
    "noise_std": "σ",
}


def seed_statistics(result: RunResult, out_dir: Path) -> list[Path]:
    """``seed_bands.png`` (median and 10–90 % band over members) and ``failures_histogram.png``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    b = result.cfg.num_seeds
    s = result.stats.numpy()
    t = np.arange(len(s)) * result.cfg.log.stats_every * result.env.dt
    fig, axes = plt.subplots(len(STAT_SIGNALS), 1, figsize=(8, 10), sharex=True)
    for i, (ax, name) in enumerate(zip(axes, STAT_SIGNALS)):
        ax.fill_between(t, s[:, i, 0], s[:, i, 2], alpha=0.3, lw=0, label="10–90 %")
        ax.plot(t, s[:, i, 1], lw=0.9, label="median")
        ax.set_ylabel(STAT_LABELS[name])
        ax.grid(alpha=0.3)
    axes[0].legend(loc="lower right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(
        f"{result.cfg.robot.name} / {result.cfg.learner.name}: {b} seeds "
        f"({result.cfg.seed}–{result.cfg.seed + b - 1}), median and 10–90 % band",
        fontsize=10,
    )
    fig.tight_layout()
    paths = [out_dir / "seed_bands.png"]
    _save(fig, paths[-1])

    failures = result.failures.numpy()
    success = sum(result.success())
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.hist(failures, bins=min(50, max(10, int(failures.max()) + 1)), color="tab:blue")
    ax.set_xlabel("failures per seed")
    ax.set_ylabel("seeds")
    ax.set_title(
        f"{b} seeds: median {np.median(failures):g} failures; success rate "
        f"{success / b:.2f} (no failure in the last half)",
        fontsize=9,
    )
    ax.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(out_dir / "failures_histogram.png")
    _save(fig, paths[-1])
    return paths

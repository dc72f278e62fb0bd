"""strategy.png: how a learned controller differs from the reference, from one start.

``pinrl-eval RUN --strategy`` picks, among the evaluation's box starts, one the member holds and
the reference (the LQR) loses, simulates both controllers from it for a short horizon, and draws
the robot's sensors (on the contact robots: the CoP, the heel and toe forces, the foot's pitch)
and the torques over time, learned beside reference. Each step's sensors are read at its state
and torque (:meth:`framework.robot.Robot.sensors`), as the env reads them in a run.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from framework.atomic import atomic_write  # noqa: E402
from framework.control.closed_loops import evaluation_env  # noqa: E402
from framework.control.rollout import Controller, closed_loop  # noqa: E402


def strategy_start(basin, member: int) -> int | None:
    """Index of the first box start ``member`` held and the reference did not (None if none;
    a start it was not tested from does not count)."""
    held = basin.held[member] & basin.starts.in_box
    if basin.tested is not None:
        held = held & basin.tested[member]
    if basin.held_lqr is not None:
        held = held & ~basin.held_lqr
    found = torch.nonzero(held).reshape(-1)
    return int(found[0]) if len(found) else None


def traces(env_src, controller: Controller, q0: torch.Tensor, v0: torch.Tensor,
           seconds: float) -> dict[str, np.ndarray]:  # fmt: skip
    """One robot's closed loop from (q0, v0) [nq], [nv]: its time [S], torques [S, nu],
    sensors [S, n_s] and the step it failed at (−1: none)."""
    env = evaluation_env(env_src, 1)
    steps = max(1, round(seconds / env.dt))
    roll = closed_loop(env, controller, q0[None], v0[None], steps)
    traj = roll.trajectory(0)
    end = len(traj.u) if traj.failure_steps == [] else traj.failure_steps[0] + 1
    q, v, u = traj.q[:end], traj.v[:end], traj.u[:end]
    sensors = np.zeros((end, len(env.sensor_names)))
    if env.sensor_names:  # at each step's state under its generalized torque, as the env reads
        tau = torch.from_numpy(np.ascontiguousarray(env.joint_torques(u.numpy())))
        sensors[:] = env.robot.sensors(q.contiguous(), v.contiguous(), tau).numpy()
    return {"t": traj.times[:end], "u": u.numpy(), "sensors": sensors,
            "failed": traj.failure_steps[0] if traj.failure_steps else -1}  # fmt: skip


def strategy_figure(runs: dict[str, dict], sensor_names: list[str], torque_names: list[str],
                    path: Path, title: str) -> Path:  # fmt: skip
    """Write the figure: one panel per sensor and per torque, one line per controller (a cross
    where it failed)."""
    names = [*sensor_names, *(f"τ {n}" for n in torque_names)]
    cols = 3
    rows = -(-len(names) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(11, 2.4 * rows), squeeze=False, sharex=True)
    for i, name in enumerate(names):
        ax = axes[i // cols, i % cols]
        for label, r in runs.items():
            y = r["sensors"][:, i] if i < len(sensor_names) else r["u"][:, i - len(sensor_names)]
            (line,) = ax.plot(r["t"], y, label=label, lw=1.2)
            if r["failed"] >= 0:
                ax.plot(r["t"][-1], y[-1], "x", color=line.get_color(), ms=8)
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3)
    for j in range(len(names), rows * cols):
        axes[j // cols, j % cols].axis("off")
    axes[0, 0].legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
    return path

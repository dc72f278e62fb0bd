"""What a run records besides its learner: the per-step log's columns, the quantiles over
members of the learning signals, and :class:`RunResult`, everything a finished run produced
before it is written (framework/outputs.py) and drawn (framework/plots.py); the success rule."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict

from framework.config import TrainConfig
from framework.diagnostics import TDMoments
from framework.env import PinocchioEnv
from framework.learner import Learner


@dataclass
class RunResult:
    """Everything a run produced, before it is written to disk."""

    cfg: TrainConfig
    env: PinocchioEnv
    learner: Learner
    log: torch.Tensor
    """[steps, M, columns] per-step record of members 0…M−1 (columns: :func:`log_columns`)."""
    failures: torch.Tensor
    """[B] number of failures per member (of any of its K robots)."""
    failure_steps: list[list[int]]
    """Per member, the control steps k whose next state x_{k+1} failed."""
    final_value: torch.Tensor
    """[B] mean V̂ over the last 5 s (and over the member's K robots)."""
    final_task_error: torch.Tensor | None
    """[B] mean robot task error over the last 5 s; None if the task has no such measure."""
    stats: torch.Tensor | None
    """[S, 5, 3] quantiles (STAT_QUANTILES) over members of STAT_SIGNALS every ``stats_every``
    steps; None for a single member."""
    wall_time: float
    """Seconds spent in the loop (imports and set-up excluded)."""
    q: torch.Tensor
    """[B·K, nq] the robots' final states."""
    v: torch.Tensor
    diverged: torch.Tensor
    """[B] number of diverged transitions per member."""
    final_checkpoint: dict
    """The checkpoint of the finished run (:func:`checkpoint`)."""
    td_moments: TDMoments | None = None
    """Second moments of (φ(x), φ(x')) of visited transitions, if ``log.td_gram_every`` > 0."""
    contact_unconverged: torch.Tensor | None = None
    """[B] contact solves per member that stopped short of their tolerance (contact robots)."""

    def last_failure_time(self) -> list[float | None]:
        """Per member, the time of its last failure in s (None if it never failed)."""
        return [round((s[-1] + 1) * self.env.dt, 9) if s else None for s in self.failure_steps]

    def success(self) -> list[bool]:
        """Per member: no failure of any of its K robots in the last half of the run
        (:func:`succeeded`)."""
        return [succeeded(s[-1] if s else None, self.cfg.steps) for s in self.failure_steps]


def succeeded(last_failure_step: int | None, steps: int) -> bool:
    """The success rule, counted in control steps: no failure in the last half of ``steps``.
    A failure at step k is of x_{k+1}; it lies in the first half if 2(k + 1) < steps."""
    return last_failure_step is None or 2 * (last_failure_step + 1) < steps


STAT_SIGNALS = ("value", "abs_q", "u", "td_error", "noise_std")
"""Signals whose quantiles over members are recorded: V̂, ‖q‖, u (‖u‖ if several joints), δ, σ."""
STAT_QUANTILES = (0.1, 0.5, 0.9)


def stat_signals(td: TensorDict) -> torch.Tensor:
    """[5, B]: V̂, ‖q‖ (|x| for the pendulum), u (‖u‖ if several joints), δ, σ of each member."""
    u = td["action"]
    return torch.stack(
        (
            td["state_value"],
            td["q"].norm(dim=-1),
            u[:, 0] if u.shape[-1] == 1 else u.norm(dim=-1),
            td["td_error"],
            td["noise_std"],
        )
    )


def row_quantiles(x: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    """``torch.quantile(x, q, dim=1).T`` ([S, n] → [S, len(q)]) by its own arithmetic (ranks
    q·(n − 1), ``lerp`` between the order statistics either side; NaN if a row has one), but
    the order statistics from ``np.partition`` rather than a full sort: at [5, 1024] torch's
    sort takes ~190 µs here, the partition ~80. The same numbers (tested), but where −0.0 and
    +0.0 tie either sort may pick either, so a zero quantile's sign may differ."""
    ranks = q * (x.shape[1] - 1)
    below, above = ranks.long(), ranks.ceil().long()
    xs = x.numpy()
    part = np.partition(xs, np.union1d(below.numpy(), above.numpy()), axis=1)
    lo = torch.from_numpy(part[:, below.numpy()])
    out = lo.lerp_(torch.from_numpy(part[:, above.numpy()]), ranks - below)
    nan_rows = np.isnan(xs).any(1)
    if nan_rows.any():
        out[torch.from_numpy(nan_rows)] = float("nan")
    return out


def log_columns(env: PinocchioEnv) -> list[str]:
    """Names of the per-step record's columns."""
    robot = env.robot
    return [
        *robot.state_names(),
        *robot.command_names(),
        *robot.action_names(),
        "value",
        "td_error",
        "noise_std",
        *env.sensor_names,
        *(env.pushes.names if env.pushes.active else []),
        "failure",
        "diverged",
    ]

"""The fixed set of starts a learned controller is evaluated from (framework/control/evaluation.py):
a grid or a seeded sample over a box of offsets (δq, δv) around the robot's equilibrium, plus
velocity kicks, each with its task command where the task has them; and how many of them each
member is tested from."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from framework.commands import test_commands
from framework.configuration import ConfigurationSpace
from framework.errors import ConfigError
from framework.starts import box, offset_state

EVAL_STARTS = ("auto", "grid", "sample")


@dataclass
class TestStarts:
    """The fixed set of S starts a learned controller is evaluated from."""

    q: torch.Tensor
    """[S, nq]."""
    v: torch.Tensor
    """[S, nv]."""
    offset: torch.Tensor
    """[S, nq + nv] offset (δq, δv) of each start from the equilibrium."""
    kick: torch.Tensor
    """[S] the kick k of a kick start (its velocity offset ±k on one joint), 0 for box starts."""
    box_low: torch.Tensor
    box_high: torch.Tensor
    grid: bool
    """The box starts are a grid (else a uniform sample)."""
    command: torch.Tensor | None = None
    """[S, k] the task's command at each start (framework/commands.py), drawn uniformly over
    its box from ``eval.seed``; None: the task has none."""

    @property
    def in_box(self) -> torch.Tensor:
        """Bool [S]: the start is one of the box's (not a kick)."""
        return self.kick == 0


def grid_axis(low: float, high: float, points: int, circle: bool) -> torch.Tensor:
    """``points`` values low … high (one if low = high); on a circle spanned whole (high − low
    = 2π), low … high less its last point, which is the first again."""
    if not high > low:
        return torch.tensor([low], dtype=torch.float64)
    if circle and high - low >= 2 * math.pi - 1e-9:
        return torch.linspace(low, high, points + 1, dtype=torch.float64)[:-1]
    return torch.linspace(low, high, points, dtype=torch.float64)


def _is_grid(cfg, robot) -> bool:
    return cfg.starts == "grid" or (cfg.starts == "auto" and robot.model.nv == 1)


SAMPLE_FROM = 1 << 24
"""Robot-steps of an evaluation below which every member is tested from every start."""
MIN_STARTS = 16
"""The fewest box starts a sampled member is tested from."""


def starts_per_member(cfg, members: int, box_starts: int, steps: int, loop_steps: int) -> int:
    """How many box starts each member is tested from (``eval.starts_per_member``, an
    EvalConfig's): all ``box_starts``, unless ``members`` × ``box_starts`` × ``steps``
    robot-steps exceed both :data:`SAMPLE_FROM` and the loop's ``members`` × ``loop_steps``
    (robot-steps of the run's loop, 0 if unknown); then as many as fit the loop's (≥ 16)."""
    if cfg.starts_per_member is not None:
        return min(box_starts, cfg.starts_per_member)
    full = box_starts * steps
    if members * full <= SAMPLE_FROM or not loop_steps or full <= loop_steps:
        return box_starts
    return min(box_starts, max(MIN_STARTS, loop_steps // steps))


def check_evaluation_size(cfg, robot, controllers: int) -> int:
    """The number S of test starts of ``cfg`` (before those that already fail are left out),
    counted without building them; ConfigError if S × ``controllers`` closed loops exceed
    ``cfg.max_rollouts`` (the bound of every member from every start, sampled or not)."""
    lo, hi = box(robot, cfg.low, cfg.high, "eval")
    spanned = int((hi > lo).sum())
    kicks = 2 * robot.model.nv * len(cfg.kicks)
    grid = _is_grid(cfg, robot)
    count = (cfg.grid_points**spanned if grid else cfg.samples) + kicks
    if count * controllers > cfg.max_rollouts:
        what = (f"a grid of {cfg.grid_points} points on {spanned} entries" if grid
                else f"{cfg.samples} samples")  # fmt: skip
        raise ConfigError(
            "eval.starts", cfg.starts,
            f"at most eval.max_rollouts={cfg.max_rollouts:,} closed loops, here {what}: "
            f"{count:,} starts × {controllers} controllers = {count * controllers:,} (fewer "
            "eval.grid_points, eval.starts=sample, fewer num_seeds, or a larger eval.max_rollouts)",
        )  # fmt: skip
    return count


def test_starts(cfg, robot) -> TestStarts:
    """The starts of ``cfg`` (an :class:`~framework.config.EvalConfig`) for ``robot``.

    Box starts that already fail are left out; a set left empty, or one over
    ``cfg.max_rollouts``, is refused (ConfigError).
    """
    check_evaluation_size(cfg, robot, 1)
    lo, hi = box(robot, cfg.low, cfg.high, "eval")
    n, nq, nv = len(lo), robot.model.nq, robot.model.nv
    grid = _is_grid(cfg, robot)
    if grid:
        axes = [grid_axis(a, b, cfg.grid_points, i in robot.wrapped_v) for i, (a, b)
                in enumerate(zip(lo.tolist(), hi.tolist()))]  # fmt: skip
        offset = torch.cartesian_prod(*axes).reshape(-1, n)
    else:
        g = torch.Generator().manual_seed(int(cfg.seed))
        offset = lo + (hi - lo) * torch.rand(cfg.samples, n, generator=g, dtype=torch.float64)
    kicks = []
    for k in cfg.kicks:
        for j in range(robot.model.nv):
            for sign in (1.0, -1.0):
                d = torch.zeros(n, dtype=torch.float64)
                d[nv + j] = sign * k
                kicks.append((d, k))
    kick = torch.zeros(len(offset), dtype=torch.float64)
    if kicks:
        offset = torch.cat((offset, torch.stack([d for d, _ in kicks])))
        kick = torch.cat((kick, torch.tensor([k for _, k in kicks], dtype=torch.float64)))
    x = offset_state(robot, ConfigurationSpace(robot.model), offset)
    q, v = x[:, :nq].contiguous(), x[:, nq:].contiguous()
    keep = ~robot.failure(q, v)
    if not keep.any():
        raise ConfigError(
            "eval", f"box {lo.tolist()} … {hi.tolist()}",
            "a start set with at least one start that does not already fail",
        )  # fmt: skip
    command = test_commands(robot, int(cfg.seed), len(q))
    command = None if command is None else command[keep]
    return TestStarts(q[keep], v[keep], offset[keep], kick[keep], lo, hi, grid, command)

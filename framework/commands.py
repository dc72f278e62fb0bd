"""Task commands: a per-robot target c [k] that a task is conditioned on (a reach's target
position), drawn anew at each start from the robot's own stream.

A robot whose :meth:`~framework.robot.Robot.command_box` is not None has them. The controller
observes x = (the robot's observation, c); the reward, the task error and the model-based
reference's set point (:meth:`~framework.robot.Robot.set_points`) read each robot's own c. Row
b·K + j draws from member b's stream :data:`COMMAND_STREAM` (robot j's, as the starts do), so a
member's commands are the same alone as in a batch, and a resumed run draws the same ones.
"""

from __future__ import annotations

import numpy as np
import torch

from framework.seeding import row_generators

COMMAND_STREAM = 17
"""The member generator stream of the commands (framework/seeding.py)."""


def command_box(robot) -> tuple[torch.Tensor, torch.Tensor] | None:
    """(low, high) [k] of ``robot``'s commands as float64 tensors; None: it has none."""
    found = robot.command_box()
    if found is None:
        return None
    low, high = (torch.as_tensor(np.asarray(x, dtype=np.float64)) for x in found)
    return low, high


def command_centre(robot) -> torch.Tensor | None:
    """The middle of the command box [k] (a robot without commands: None)."""
    found = command_box(robot)
    return None if found is None else (found[0] + found[1]) / 2


def observed(robot, q: torch.Tensor, v: torch.Tensor,
             command: torch.Tensor | None = None) -> torch.Tensor:  # fmt: skip
    """The controller's input [B, d]: the robot's observation of (q, v), then the command
    [B, k] (None: the box's middle) where the robot has commands."""
    obs = robot.observation(q, v)
    centre = command_centre(robot)
    if centre is None:
        return obs
    c = centre.expand(len(obs), -1) if command is None else command
    return torch.cat((obs, c.to(obs.dtype)), -1)


def test_commands(robot, seed: int, n: int) -> torch.Tensor | None:
    """[n, k] commands of an evaluation's n starts, uniform over the box from ``seed`` + 1 (so
    not the sample of starts' own numbers), the same for every controller; None: none."""
    found = command_box(robot)
    if found is None:
        return None
    low, high = found
    g = torch.Generator().manual_seed(seed + 1)
    return low + (high - low) * torch.rand(n, len(low), generator=g, dtype=torch.float64)


class Commands:
    """The commands [B, k] of B robots: each drawn uniformly over the robot's command box at
    each of its starts, from its own generator."""

    def __init__(self, robot, seeds: list[int], num_envs: int = 1):
        self.low, self.high = command_box(robot)
        self.num_envs = num_envs
        self.reseed(seeds)
        self.values = ((self.low + self.high) / 2).expand(len(self.generators), -1).clone()
        """[B, k] each robot's command now (the box's middle until its first start)."""

    def reseed(self, seeds: list[int]) -> None:
        """Member i draws from seed ``seeds[i]`` from now on."""
        self.generators = row_generators(list(seeds), self.num_envs, COMMAND_STREAM)

    def draw(self, row: int) -> torch.Tensor:
        """One command [k] of row ``row`` from its generator."""
        u = torch.rand(len(self.low), generator=self.generators[row], dtype=torch.float64)
        return self.low + (self.high - self.low) * u

    def restart(self, mask: np.ndarray | None = None) -> None:
        """The rows in ``mask`` [B] (None: all) start again: each draws its next command."""
        rows = range(len(self.values)) if mask is None else np.flatnonzero(mask).tolist()
        for i in rows:
            self.values[i] = self.draw(i)

    def set(self, values: torch.Tensor) -> None:
        """Every row's command, given [B, k] (an evaluation's, the same for each controller)."""
        self.values.copy_(values)

    def of(self, rows: np.ndarray | None = None) -> torch.Tensor:
        """The commands [n, k] of ``rows`` (None: every row)."""
        return self.values if rows is None else self.values[torch.from_numpy(np.asarray(rows))]

    def state_dict(self) -> dict:
        """Generator states and the commands now (a resumed run goes on with both)."""
        return {"generators": [g.get_state() for g in self.generators],
                "values": self.values.clone()}  # fmt: skip

    def load_state_dict(self, state: dict) -> None:
        """Inverse of :meth:`state_dict`."""
        for g, s in zip(self.generators, state["generators"]):
            g.set_state(s)
        self.values.copy_(state["values"])

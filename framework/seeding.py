"""Per-member random streams: member i's numbers come from its own seed, not from its batch.

:class:`NoiseTable` draws N(0, 1) a chunk of steps at a time from one generator per row (a
Python loop over rows once per chunk, not per step): the exploration noise of the learners
(learners/noise.py) and the sensor noise of a perturbed plant (framework/plant.py)."""

from __future__ import annotations

import torch
from torch import nn


def member_generator(seed: int, stream: int) -> torch.Generator:
    """A generator for member ``seed``'s stream ``stream`` (1 = critic, 2 = actor, 11 = starts,
    12 = pushes).

    Mixing the stream in keeps each stream uncorrelated with the member's exploration noise,
    whose generator is seeded with the bare seed.
    """
    mixed = (int(seed) * 0x9E3779B97F4A7C15 + int(stream) * 0xBF58476D1CE4E5B9) % 2**63
    return torch.Generator().manual_seed(mixed)


def row_generators(seeds: list[int], num_envs: int, stream: int) -> list[torch.Generator]:
    """One generator per env row b·K + j: member b's robot j draws from its own stream, and
    robot 0's is the member's (so K = 1 is the one-robot run)."""
    return [member_generator(s, stream + 1000 * j) for s in seeds for j in range(num_envs)]


class NoiseTable(nn.Module):
    """n_k [B, dim] for k = 0, 1, …; each value held for ``hold_steps`` control steps; row i
    draws from its own generator, a chunk of steps at a time."""

    def __init__(self, seeds: list[int], dim: int, hold_steps: int = 1, chunk: int = 1024,
                 generators: list[torch.Generator] | None = None):  # fmt: skip
        super().__init__()
        self.seeds, self.dim, self.hold_steps, self.chunk = list(seeds), dim, hold_steps, chunk
        self.generators = generators or [torch.Generator().manual_seed(int(s)) for s in seeds]
        """Row i's generator: seeded with ``seeds[i]`` (the exploration noise's), or given."""
        self._at = [0, chunk]
        """[step, position in the table] (a list: nn.Module's __setattr__ costs µs a call);
        position = chunk: the next draw refills."""
        self._table = torch.empty(chunk, len(self.generators), dim, dtype=torch.float64)
        """Step-major [chunk, B, dim]: step j's draws are one contiguous block."""
        self._rows: list[torch.Tensor] = []  # the table's steps as views (a list index per step)
        self._block: torch.Tensor | None = None  # member-major draws, before the table

    @property
    def step(self) -> int:
        """Control steps drawn so far."""
        return self._at[0]

    def _refill(self) -> None:
        # each member's draws into its contiguous block, then per entry one 2-D transposing
        # copy into the step-major table (the same numbers; drawing straight into the table
        # strides every draw, and a 3-D transposing copy is ~5× slower than 2-D ones)
        if self._block is None:
            self._block = torch.empty(len(self.generators), self.chunk, self.dim,
                                      dtype=torch.float64)  # fmt: skip
        rows = self._block.unbind(0)
        for i, g in enumerate(self.generators):
            torch.randn(self.chunk, self.dim, generator=g, dtype=torch.float64, out=rows[i])
        for j in range(self.dim):
            self._table[:, :, j].copy_(self._block[:, :, j].T)
        self._rows = list(self._table.unbind(0))
        self._at[1] = 0

    def next(self) -> torch.Tensor:
        """The noise for this control step, [B, dim]."""
        at = self._at
        if at[0] % self.hold_steps == 0:
            if at[1] == self.chunk:
                self._refill()
            at[1] += 1
        at[0] += 1
        return self._rows[at[1] - 1]

    def get_extra_state(self) -> dict:
        """Generator states and position, so a resumed run draws the same numbers."""
        return {
            "generators": [g.get_state() for g in self.generators],
            "step": self._at[0],
            "pos": self._at[1],
            "table": self._table.transpose(0, 1).clone(),  # [B, chunk, dim], as it always was
        }

    def set_extra_state(self, state: dict) -> None:
        """Inverse of :meth:`get_extra_state`."""
        for g, s in zip(self.generators, state["generators"]):
            g.set_state(s)
        self._at = [state["step"], state["pos"]]
        self._table.copy_(state["table"].transpose(0, 1))
        self._rows = list(self._table.unbind(0))

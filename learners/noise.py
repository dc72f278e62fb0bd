"""Exploration noise n ~ N(0, 1), one generator per member (the paper's noise "time lookup table").

Member i draws from its own ``torch.Generator`` seeded with ``seeds[i]``, so a member's
noise sequence does not depend on the batch it runs in. Draws are made a chunk of steps
at a time (a Python loop over members once per chunk, not per step).
"""

from __future__ import annotations

import torch
from torch import nn


class NoiseTable(nn.Module):
    """n_k [B, dim] for k = 0, 1, …; each value held for ``hold_steps`` control steps."""

    def __init__(self, seeds: list[int], dim: int, hold_steps: int = 1, chunk: int = 1024):
        super().__init__()
        self.seeds, self.dim, self.hold_steps, self.chunk = list(seeds), dim, hold_steps, chunk
        self.generators = [torch.Generator().manual_seed(int(s)) for s in self.seeds]
        self._at = [0, chunk]
        """[step, position in the table] (a list: nn.Module's __setattr__ costs µs a call);
        position = chunk: the next draw refills."""
        self._table = torch.empty(chunk, len(self.seeds), dim, dtype=torch.float64)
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


class OUNoise(NoiseTable):
    """Ornstein–Uhlenbeck noise n_k = a·n_{k−1} + √(1 − a²)·ε_k [B, dim], ε_k from NoiseTable.

    n_0 = ε_0, so n_k ~ N(0, 1) at every k with correlation a^|j−k| (a = e^{−dt/τ}); each
    member keeps its own generator, so it does not depend on its batch.
    """

    def __init__(self, seeds: list[int], dim: int, decay: float, chunk: int = 1024):
        super().__init__(seeds, dim, 1, chunk)
        self.decay = decay
        self._state = torch.zeros(len(self.seeds), dim, dtype=torch.float64)

    def next(self) -> torch.Tensor:
        """The noise for this control step, [B, dim]."""
        first = self.step == 0
        eps = super().next()
        if first:
            self._state.copy_(eps)
        else:
            self._state.mul_(self.decay).add_(eps, alpha=(1.0 - self.decay**2) ** 0.5)
        return self._state.clone()

    def get_extra_state(self) -> dict:
        """NoiseTable's state and the current n."""
        return {**super().get_extra_state(), "ou_state": self._state.clone()}

    def set_extra_state(self, state: dict) -> None:
        """Inverse of :meth:`get_extra_state`."""
        super().set_extra_state(state)
        self._state.copy_(state["ou_state"])

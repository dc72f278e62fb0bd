"""Exploration noise n ~ N(0, 1), one generator per member (the paper's noise "time lookup table").

Member i draws from its own ``torch.Generator`` seeded with ``seeds[i]``, so a member's
noise sequence does not depend on the batch it runs in. Draws are made a chunk of steps
at a time (a Python loop over members once per chunk, not per step).
"""

from __future__ import annotations

import torch

from framework.seeding import NoiseTable

__all__ = ["NoiseTable", "OUNoise"]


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

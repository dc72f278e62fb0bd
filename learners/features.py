"""Normalized Gaussian radial basis functions (sec. III): b_k = a_k / Σ_l a_l."""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import nn

from framework.errors import ConfigError


@dataclass
class RBFConfig:
    """A regular grid of Gaussian centres over the observation box."""

    num_centres: list[int] = field(default_factory=lambda: [10, 10])
    """Centres per observation dimension (the paper's 10×10 basis)."""
    low: list[float] = field(default_factory=lambda: [-0.3, -1.0])
    """Lowest centre per dimension: x at the failure angle, ẋ (the paper is silent)."""
    high: list[float] = field(default_factory=lambda: [0.3, 1.0])
    """Highest centre per dimension."""
    size: list[float] | None = None
    """s_k per dimension; null = 1 / grid spacing (neighbouring centres at a = e^-1)."""

    def validate(self, prefix: str, obs_dim: int | None = None) -> None:
        """Refuse grids that are empty, inverted or of the wrong dimension."""
        n = len(self.num_centres)
        if obs_dim is not None and n != obs_dim:
            raise ConfigError(f"{prefix}.num_centres", self.num_centres, f"a list of {obs_dim} ints")
        for name in ("low", "high") + (("size",) if self.size is not None else ()):
            if len(getattr(self, name)) != n:
                raise ConfigError(f"{prefix}.{name}", getattr(self, name), f"a list of {n} numbers")
        for k in self.num_centres:
            if k < 2:
                raise ConfigError(f"{prefix}.num_centres", self.num_centres, "≥ 2 per dimension")
        if any(lo >= hi for lo, hi in zip(self.low, self.high)):
            raise ConfigError(f"{prefix}.high", self.high, "each > the matching low")
        if self.size is not None and any(s <= 0 for s in self.size):
            raise ConfigError(f"{prefix}.size", self.size, "each > 0, or null")


class RBFFeatures(nn.Module):
    """φ(x) [B, K]: b_k = a_k/Σ_l a_l, a_k = exp(−‖s ⊙ (x − c_k)‖²).

    Computed as a softmax of −‖s ⊙ (x − c_k)‖², which is the same quantity and does not
    underflow to 0/0 far from every centre.
    """

    def __init__(self, cfg: RBFConfig, dtype: torch.dtype = torch.float64):
        super().__init__()
        axes = [
            torch.linspace(lo, hi, n, dtype=dtype)
            for lo, hi, n in zip(cfg.low, cfg.high, cfg.num_centres)
        ]
        centres = torch.cartesian_prod(*axes).reshape(-1, len(axes))
        if cfg.size is None:
            size = torch.tensor(
                [(n - 1) / (hi - lo) for lo, hi, n in zip(cfg.low, cfg.high, cfg.num_centres)],
                dtype=dtype,
            )
        else:
            size = torch.tensor(cfg.size, dtype=dtype)
        self.register_buffer("centres", centres)  # c_k [K, d]
        self.register_buffer("size", size)  # s [d]

    @property
    def num_features(self) -> int:
        """K, the number of basis functions."""
        return self.centres.shape[0]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """φ(x) for x [B, d]."""
        sq_dist = ((x.unsqueeze(-2) - self.centres) * self.size).square().sum(-1)
        return torch.softmax(-sq_dist, dim=-1)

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
    """Centres per observation dimension (the paper's 10×10 basis). The whole default grid is
    the paper's (x, ẋ); on a robot with other observations it becomes n per dimension over its
    start box (n^d ≤ 1000: ``learners.rbf_actor_critic.sized_grid``)."""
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
            raise ConfigError(
                f"{prefix}.num_centres", self.num_centres, f"a list of {obs_dim} ints"
            )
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
    """φ(x) [B, K]: b_k = a_k/Σ_l a_l, a_k = exp(−‖s ⊙ (x − c_k)‖²), centres on a regular grid.

    On a full grid a_k is a product over dimensions and so is Σ_l a_l, hence φ(x) is the
    outer product of one 1-D normalized Gaussian per dimension: B·Σ_d n_d exponentials
    instead of B·K·d. Each 1-D factor is a softmax, which does not underflow to 0/0 far
    from every centre. Feature k is centre ``centres[k]`` (row-major, last dimension fastest).
    """

    def __init__(self, cfg: RBFConfig, dtype: torch.dtype = torch.float64):
        super().__init__()
        n = list(cfg.num_centres)
        axes = [torch.linspace(lo, hi, k, dtype=dtype) for lo, hi, k in zip(cfg.low, cfg.high, n)]
        if cfg.size is None:
            size = [(k - 1) / (hi - lo) for lo, hi, k in zip(cfg.low, cfg.high, n)]
        else:
            size = list(cfg.size)
        self.register_buffer("centres", torch.cartesian_prod(*axes).reshape(-1, len(n)))  # c_k
        self.register_buffer("size", torch.tensor(size, dtype=dtype))  # s [d]
        # per-dimension centres padded to [d, n_max]; padded slots get a logit of −∞ (weight 0)
        padded = torch.zeros(len(n), max(n), dtype=dtype)
        pad = torch.ones(len(n), max(n), dtype=torch.bool)
        for i, a in enumerate(axes):
            padded[i, : len(a)], pad[i, : len(a)] = a, False
        self.register_buffer("axis_centres", padded)
        self.register_buffer("axis_pad", pad if pad.any() else None)
        keep = (~pad[0]).nonzero().flatten()
        for i in range(1, len(n)):
            keep = (keep[:, None] * max(n) + (~pad[i]).nonzero().flatten()).flatten()
        self.register_buffer("keep", keep if pad.any() else None)

    @property
    def num_features(self) -> int:
        """K, the number of basis functions."""
        return self.centres.shape[0]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """φ(x) [..., K] for x [..., d], in torch ops (any batch shape).

        Dimension-major [d, ..., n_max]: each dimension's coordinates contiguous, which makes
        the broadcast over the centres ~3× cheaper at large B; the same ops, the same bits.
        """
        xd = x.movedim(-1, 0).contiguous().unsqueeze(-1)  # [d, ..., 1]
        grid = (len(xd),) + (1,) * (xd.dim() - 2) + (-1,)
        z = (xd - self.axis_centres.view(grid)) * self.size.view(grid[:-1] + (1,))
        z = z.square_().neg_()
        if self.axis_pad is not None:
            z = z.masked_fill(self.axis_pad.view(grid), float("-inf"))
        p = (z - z.amax(-1, keepdim=True)).exp_()  # [d, ..., n_max]: a 1-D softmax per dim
        p = p.div_(p.sum(-1, keepdim=True))
        phi = p[0]
        for i in range(1, len(p)):
            phi = (phi.unsqueeze(-1) * p[i].unsqueeze(-2)).flatten(-2)
        return phi if self.keep is None else phi[..., self.keep]

"""Normalized Gaussian radial basis functions (sec. III): b_k = a_k / Σ_l a_l."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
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

        self._arrays: tuple = ()
        self._numpy = _numpy_matches(self)

    @property
    def num_features(self) -> int:
        """K, the number of basis functions."""
        return self.centres.shape[0]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """φ(x) [..., K] for x [..., d]."""
        small = x.dim() == 2 and len(x) <= NUMPY_ROWS
        if self._numpy and small and x.dtype == torch.float64 and not x.requires_grad:
            return torch.from_numpy(self.numpy_forward(x.numpy()))
        return self.torch_forward(x)

    def torch_forward(self, x: torch.Tensor) -> torch.Tensor:
        """φ(x) in torch ops (any batch shape).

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

    def _numpy_buffers(self) -> tuple:
        """numpy views of the buffers, made again only if a buffer was replaced (``.to()``)."""
        b = self._buffers
        if not self._arrays or self._arrays[-1] is not b["axis_centres"]:
            pad, keep = b["axis_pad"], b["keep"]
            self._arrays = (b["axis_centres"].numpy(), b["size"].numpy()[:, None],
                            None if pad is None else pad.numpy(),
                            None if keep is None else keep.numpy(), b["axis_centres"])  # fmt: skip
        return self._arrays[:4]

    def numpy_forward(self, x: np.ndarray, torch_sums: bool = True) -> np.ndarray:
        """φ(x) [B, K] for x [B, d] in numpy, the same arithmetic as :meth:`torch_forward`
        (its sums by torch, whose order of addition numpy's does not follow, unless
        ``torch_sums`` is false), so the same bits where :func:`_numpy_matches` found them
        equal; numpy costs less per call at small B."""
        c, s, pad, keep = self._numpy_buffers()
        z = x[..., None] - c
        z *= s
        np.square(z, out=z)
        np.negative(z, out=z)
        if pad is not None:
            z[..., pad] = -np.inf
        z -= z.max(-1, keepdims=True)
        p = np.exp(z, out=z)
        if torch_sums:  # torch's order of addition, for torch's bits
            p /= torch.from_numpy(p).sum(-1, keepdim=True).numpy()
        else:
            p /= p.sum(-1, keepdims=True)
        phi = p[..., 0, :]
        for i in range(1, p.shape[-2]):
            phi = (phi[..., :, None] * p[..., i, None, :]).reshape(
                len(x), phi.shape[-1] * p.shape[-1]
            )
        return phi if keep is None else phi[..., keep]


NUMPY_ROWS = 64
"""Batches of up to this many rows take :meth:`RBFFeatures.numpy_forward` (when it matches)."""


def _numpy_matches(features: RBFFeatures) -> bool:
    """Whether numpy_forward gives torch_forward's bits on a probe batch on this machine
    (torch's kernels and numpy's exp may round differently elsewhere; then torch is used)."""
    d, n = features.axis_centres.shape
    if n < 4 or n >= 256:
        return False
    g = torch.Generator().manual_seed(0)
    lo, hi = features.axis_centres.amin(-1), features.axis_centres.amax(-1)
    x = lo + (hi - lo) * (3 * torch.rand(NUMPY_ROWS, d, generator=g, dtype=torch.float64) - 1)
    return torch.equal(
        features.torch_forward(x), torch.from_numpy(features.numpy_forward(x.numpy()))
    )

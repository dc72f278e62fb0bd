"""TorchRL's ``TanhNormal.log_prob`` without building the distribution (PPO's per-step path).

Building a ``TanhNormal`` and scoring an action through its transforms costs ~10× the arithmetic
at a few hundred rows; :func:`tanh_normal_log_prob` runs the same tensor ops in the same order:
the inverse of tanh ∘ affine, the transforms' log-det-Jacobians, the base Normal's density.
"""

from __future__ import annotations

import math

import torch
from torch.nn import functional as F


def tanh_normal_log_prob(
    a: torch.Tensor, loc: torch.Tensor, scale: torch.Tensor, low: torch.Tensor, high: torch.Tensor
) -> torch.Tensor:
    """``TanhNormal(loc, scale, low=low, high=high).log_prob(a)`` [B, …] (event dim: the last),
    bit for bit (its ``safe_tanh`` and ``tanh_loc=False`` defaults; for acting, no gradient)."""
    lim = 1.0 - torch.finfo(a.dtype).resolution  # SafeTanhTransform's clamp
    affine = bool((high != 1.0).any() or (low != -1.0).any())  # else TanhNormal has no affine
    y = (a - (high + low) / 2) / ((high - low) / 2) if affine else a
    x = y.clamp(-lim, lim).atanh()  # the Normal's sample
    ladj = 2.0 * (math.log(2.0) - x - F.softplus(-2.0 * x))  # TanhTransform's
    if affine:
        ladj = ladj + torch.abs((high - low) / 2).log().expand(x.shape)
    log_prob = 0.0 - ladj.reshape(*x.shape[:-1], -1).sum(-1)
    normal = -((x - loc) ** 2) / (2 * scale**2) - scale.log() - math.log(math.sqrt(2 * math.pi))
    return log_prob + normal.reshape(*x.shape[:-1], -1).sum(-1)

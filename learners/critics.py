"""Linear critic V̂(x) = φ(x)ᵀw (eq. 2), TD error (eq. 5–6), Baird's residual gradient (eq. 7–9)."""

from __future__ import annotations

import torch


def linear_value(features: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """V̂ = φᵀw (eq. 2), batched: φ [B, K], w [B, K] → [B]."""
    return (features * weights).sum(-1)


def td_error(
    reward: torch.Tensor, value: torch.Tensor, next_value: torch.Tensor, gamma: float
) -> torch.Tensor:
    """δ = r − (V̂(x) − γV̂(x')) (eq. 5–6)."""
    return reward + gamma * next_value - value


def residual_direction(
    features: torch.Tensor,
    next_features: torch.Tensor,
    gamma: float,
    terminal: torch.Tensor | None = None,
) -> torch.Tensor:
    """φ(x) − γφ(x') [B, K]: δ = r − (φ(x) − γφ(x'))ᵀw (eq. 6) and eq. 9 moves w along it.

    Members flagged in ``terminal`` [B] have V̂(x') = 0: their φ(x') is taken as zero.
    """
    if terminal is None:
        return features.sub(next_features, alpha=gamma)
    coef = (~terminal).unsqueeze(-1).to(features.dtype).mul_(-gamma)
    return torch.addcmul(features, coef, next_features)


def residual_gradient_step(
    weights: torch.Tensor, td: torch.Tensor, direction: torch.Tensor, lr: float
) -> torch.Tensor:
    """w ← w + η δ (φ(x) − γφ(x')) (eq. 9), in place: descent on ½δ² through V̂(x) and V̂(x').

    Rows whose δ is not finite are left unchanged, so a diverged member never poisons w.
    """
    step = torch.nan_to_num(td, nan=0.0, posinf=0.0, neginf=0.0).mul_(lr)
    return weights.addcmul_(step.unsqueeze(-1), direction)


def stable_lr_bound(gamma: float) -> float:
    """2/(1+γ)²: below it eq. 9 is stable for any normalized φ, as ‖φ − γφ'‖² ≤ (1+γ)²."""
    return 2.0 / (1.0 + gamma) ** 2


def max_value(gamma: float, r_max: float = 1.0) -> float:
    """V_max = Σ_t γ^t · r_max = r_max / (1 − γ): the largest value V̂ can reach (sec. I-C)."""
    return r_max / (1.0 - gamma)

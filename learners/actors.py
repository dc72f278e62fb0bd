"""The noise-perturbed actor (eq. 10–11) and its noise schedule σ_k."""

from __future__ import annotations

import torch


def noise_std(
    value: torch.Tensor, sigma0: float, v_max: float, floor: float = 0.08
) -> torch.Tensor:
    """σ = σ0·min(1, max(floor, (V_max − V̂)/V_max)) (sec. I-C), batched [B]."""
    return torch.rsub(value, 1.0, alpha=1.0 / v_max).clamp_(min=floor, max=1.0).mul_(sigma0)


def actor_preactivation(features: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """A(x; w_a) = φ(x)ᵀw_a: φ [B, K], w_a [B, K, nu] → [B, nu]."""
    return torch.bmm(features.unsqueeze(-2), weights).squeeze(-2)


def perturbed_action(
    preactivation: torch.Tensor, u_max: float, sigma: torch.Tensor, noise: torch.Tensor
) -> torch.Tensor:
    """u = u_max·tanh(A) + σ·n (eq. 11); σ [B], n [B, nu]."""
    return torch.addcmul(u_max * torch.tanh(preactivation), sigma.unsqueeze(-1), noise)


def actor_step(
    weights: torch.Tensor, td: torch.Tensor, noise: torch.Tensor, grad_a: torch.Tensor, lr: float
) -> torch.Tensor:
    """w_a ← w_a + η_A δ n ∂A/∂w_a (eq. 10), in place; for linear A, ∂A/∂w_a = φ [B, K].

    Rows whose δ is not finite are left unchanged.
    """
    step = torch.nan_to_num(td, nan=0.0, posinf=0.0, neginf=0.0).mul_(lr)
    return weights.addcmul_(grad_a.unsqueeze(-1), (step.unsqueeze(-1) * noise).unsqueeze(-2))

"""Conditioning of the residual-gradient problem: E[ψψᵀ], ψ = φ(x) − γφ(x'), over visited states.

The paper attributes the poor runs near γ ≈ 0.9 to a basis "almost singular" there. The
moments E[φφᵀ], E[φφ'ᵀ], E[φ'φ'ᵀ] of the visited transitions give E[ψψᵀ] for every γ:
E[ψψᵀ] = A − γ(B + Bᵀ) + γ²C. Basis functions the robot never comes near make every such
matrix singular whatever γ is; the condition number is therefore taken on the visited
subspace: the eigenvectors of A = E[φφᵀ] with eigenvalue ≥ ``rel_eps`` · the largest.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class TDMoments:
    """Running sums of φφᵀ, φφ'ᵀ, φ'φ'ᵀ per member ([B, K, K] each) and their sample count."""

    a: torch.Tensor
    b: torch.Tensor
    c: torch.Tensor
    n: int = 0

    @classmethod
    def zeros(cls, batch: int, k: int) -> TDMoments:
        """Empty sums for ``batch`` members and ``k`` features."""
        z = torch.zeros(batch, k, k, dtype=torch.float64)
        return cls(z, z.clone(), z.clone())

    def add(self, phi: torch.Tensor, next_phi: torch.Tensor) -> None:
        """Add one transition per member (φ' = 0 for a terminal x', as in the update)."""
        p, q = phi.unsqueeze(-1), next_phi.unsqueeze(-1)
        self.a.baddbmm_(p, p.mT)
        self.b.baddbmm_(p, q.mT)
        self.c.baddbmm_(q, q.mT)
        self.n += 1

    def gram(self, gamma: float, pooled: bool = False) -> torch.Tensor:
        """E[ψψᵀ] at discount γ, per member [B, K, K] (or over all members [K, K])."""
        a, b, c = (m.sum(0) if pooled else m for m in (self.a, self.b, self.c))
        g = a - gamma * (b + b.mT) + gamma**2 * c
        return g / (self.n * (self.a.shape[0] if pooled else 1))

    def _visited(self, rel_eps: float) -> tuple[torch.Tensor, torch.Tensor]:
        """Eigenvalues and eigenvectors of the pooled A kept as the visited subspace."""
        lam, vec = torch.linalg.eigh(self.gram(0.0, pooled=True))
        keep = lam >= rel_eps * lam[-1]
        return lam[keep], vec[:, keep]

    def visited_condition(self, gamma: float, rel_eps: float = 1e-6) -> float:
        """Condition number of the pooled E[ψψᵀ] on the visited subspace of the basis."""
        _, basis = self._visited(rel_eps)
        ev = torch.linalg.eigvalsh(basis.mT @ self.gram(gamma, pooled=True) @ basis)
        return (ev[-1] / ev[0].clamp_min(torch.finfo(ev.dtype).tiny)).item()

    def relative_condition(self, gamma: float, rel_eps: float = 1e-6) -> float:
        """Condition number of E[ψψᵀ] relative to E[φφᵀ]: of A^-½ E[ψψᵀ] A^-½ on the visited
        subspace. It is 1 at γ = 0, so it measures what the discount alone does to the
        problem, independent of how unevenly the basis is visited."""
        lam, basis = self._visited(rel_eps)
        w = basis / lam.sqrt()  # A^-½ on the visited subspace
        ev = torch.linalg.eigvalsh(w.mT @ self.gram(gamma, pooled=True) @ w)
        return (ev[-1] / ev[0].clamp_min(torch.finfo(ev.dtype).tiny)).item()

    def visited_dimension(self, rel_eps: float = 1e-6) -> int:
        """Number of basis directions kept as visited."""
        lam = torch.linalg.eigvalsh(self.a.sum(0))
        return int((lam >= rel_eps * lam[-1]).sum())

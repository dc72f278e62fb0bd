"""TDMoments: E[ψψᵀ] from the moments equals the direct average; conditioning measures."""

from __future__ import annotations

import pytest
import torch

from framework.diagnostics import TDMoments


def sample(n=200, b=3, k=6, seed=0):
    g = torch.Generator().manual_seed(seed)
    phi = torch.softmax(torch.randn(n, b, k, generator=g, dtype=torch.float64), -1)
    nxt = torch.softmax(torch.randn(n, b, k, generator=g, dtype=torch.float64), -1)
    return phi, nxt


def test_gram_for_any_gamma_equals_direct_average():
    phi, nxt = sample()
    m = TDMoments.zeros(3, 6)
    for p, q in zip(phi, nxt):
        m.add(p, q)
    for gamma in (0.0, 0.5, 0.9):
        psi = phi - gamma * nxt
        direct = torch.einsum("nbk,nbl->bkl", psi, psi) / len(phi)
        torch.testing.assert_close(m.gram(gamma), direct)
        torch.testing.assert_close(m.gram(gamma, pooled=True), direct.mean(0))


def test_conditioning_measures():
    phi, nxt = sample()
    m = TDMoments.zeros(3, 6)
    for p, q in zip(phi, nxt):
        m.add(p, q)
    assert m.relative_condition(0.0) == pytest.approx(1.0)
    ev = torch.linalg.eigvalsh(m.gram(0.7, pooled=True))
    assert m.visited_condition(0.7, rel_eps=0.0) == pytest.approx((ev[-1] / ev[0]).item())
    assert m.visited_dimension(rel_eps=0.0) == 6


def test_unvisited_basis_functions_are_left_out():
    phi, nxt = sample(k=4)
    pad = torch.zeros(*phi.shape[:2], 2, dtype=torch.float64)  # two features never active
    m = TDMoments.zeros(3, 6)
    for p, q in zip(torch.cat((phi, pad), -1), torch.cat((nxt, pad), -1)):
        m.add(p, q)
    assert m.visited_dimension() == 4
    assert m.visited_condition(0.8) < 1e6  # finite on the visited subspace


def test_normalized_features_make_the_problem_singular_as_gamma_goes_to_one():
    """Σ_k φ_k = Σ_k φ'_k = 1, so ψ·1 = 1 − γ: the constant direction vanishes as γ → 1."""
    phi, nxt = sample(k=5)
    m = TDMoments.zeros(3, 5)
    for p, q in zip(phi, nxt):
        m.add(p, q)
    conds = [m.relative_condition(g) for g in (0.5, 0.9, 0.99, 0.999)]
    assert conds == sorted(conds) and conds[-1] > 100 * conds[0]
    fixed = TDMoments.zeros(3, 5)  # x' = x: ψ = (1 − γ)φ, conditioned like φ for every γ
    for p in phi:
        fixed.add(p, p)
    assert fixed.relative_condition(0.99) == pytest.approx(1.0)

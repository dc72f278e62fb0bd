"""TD error (eq. 5–6) and the residual-gradient update (eq. 9): hand computation and autograd."""

from __future__ import annotations

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

from learners.critics import (
    linear_value,
    residual_direction,
    residual_gradient_step,
    stable_lr_bound,
    td_error,
)
from learners.losses import ResidualGradientLoss


def test_one_update_by_hand():
    phi = torch.tensor([[0.5, 0.3, 0.2]], dtype=torch.float64)
    phi_next = torch.tensor([[0.1, 0.6, 0.3]], dtype=torch.float64)
    w = torch.tensor([[1.0, -2.0, 0.5]], dtype=torch.float64)
    r, gamma, eta = 0.7, 0.8, 0.6
    v = 0.5 * 1 + 0.3 * -2 + 0.2 * 0.5  # 0.0
    v_next = 0.1 * 1 + 0.6 * -2 + 0.3 * 0.5  # -0.95
    delta = r + gamma * v_next - v  # -0.06
    assert abs(linear_value(phi, w).item() - v) < 1e-15
    d = td_error(
        torch.tensor([r], dtype=torch.float64),
        linear_value(phi, w),
        linear_value(phi_next, w),
        gamma,
    )
    assert abs(d.item() - delta) < 1e-15
    expected = [1.0 + eta * delta * (0.5 - 0.8 * 0.1), -2.0 + eta * delta * (0.3 - 0.8 * 0.6),
                0.5 + eta * delta * (0.2 - 0.8 * 0.3)]  # fmt: skip
    residual_gradient_step(w, d, residual_direction(phi, phi_next, gamma), eta)
    # eq. 6 written through the direction gives the same δ
    d6 = 0.7 - linear_value(
        residual_direction(phi, phi_next, gamma),
        torch.tensor([[1.0, -2.0, 0.5]], dtype=torch.float64),
    )
    assert abs(d6.item() - delta) < 1e-15
    torch.testing.assert_close(
        w[0], torch.tensor(expected, dtype=torch.float64), rtol=0, atol=1e-15
    )


class LinearValue(nn.Module):
    """V̂ = φᵀw with batched weights, as a module for autograd."""

    def __init__(self, w):
        super().__init__()
        self.w = nn.Parameter(w.clone())

    def forward(self, phi):
        return linear_value(phi, self.w)


def test_update_equals_gradient_descent_on_half_squared_td_error_through_both_values():
    g = torch.Generator().manual_seed(3)
    b, k, gamma, eta = 4, 7, 0.8, 0.6
    phi = torch.softmax(torch.randn(b, k, generator=g, dtype=torch.float64), -1)
    phi_next = torch.softmax(torch.randn(b, k, generator=g, dtype=torch.float64), -1)
    w = torch.randn(b, k, generator=g, dtype=torch.float64)
    reward = torch.rand(b, generator=g, dtype=torch.float64)
    terminated = torch.tensor([False, True, False, False])

    critic = TensorDictModule(LinearValue(w), in_keys=["features"], out_keys=["state_value"])
    loss_fn = ResidualGradientLoss(critic, gamma)
    td = TensorDict(
        {
            "features": phi,
            "next": {
                "features": phi_next,
                "reward": reward[:, None],
                "terminated": terminated[:, None],
            },
        },
        batch_size=[b],
    )
    loss = loss_fn(td)
    loss["loss_critic"].backward()
    autograd_w = w - eta * critic.module.w.grad

    analytic_w = w.clone()
    # a terminal x' contributes neither V̂(x') nor its gradient: φ(x') := 0
    phi_next_eff = torch.where(terminated[:, None], torch.zeros_like(phi_next), phi_next)
    delta = td_error(reward, linear_value(phi, w), linear_value(phi_next_eff, w), gamma)
    torch.testing.assert_close(loss["td_error"], delta)
    residual_gradient_step(analytic_w, delta, residual_direction(phi, phi_next_eff, gamma), eta)
    torch.testing.assert_close(analytic_w, autograd_w, rtol=1e-12, atol=1e-14)


def test_non_finite_td_error_leaves_weights_unchanged():
    w = torch.ones(2, 3, dtype=torch.float64)
    phi = torch.full((2, 3), 1 / 3, dtype=torch.float64)
    delta = torch.tensor([float("nan"), 1.0], dtype=torch.float64)
    residual_gradient_step(w, delta, residual_direction(phi, phi, 0.8), 0.5)
    assert torch.equal(w[0], torch.ones(3, dtype=torch.float64)) and not torch.equal(w[1], w[0])


def test_stability_bound():
    assert abs(stable_lr_bound(0.8) - 2 / 1.8**2) < 1e-15
    assert 0.6 < stable_lr_bound(0.8) < 0.62


def test_terminal_members_take_phi_next_as_zero():
    phi = torch.softmax(torch.randn(3, 5, dtype=torch.float64), -1)
    nxt = torch.softmax(torch.randn(3, 5, dtype=torch.float64), -1)
    terminal = torch.tensor([False, True, False])
    zeroed = torch.where(terminal[:, None], torch.zeros_like(nxt), nxt)
    torch.testing.assert_close(
        residual_direction(phi, nxt, 0.8, terminal), residual_direction(phi, zeroed, 0.8)
    )

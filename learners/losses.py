"""Residual-gradient critic loss as a TorchRL ``LossModule`` (eq. 7), for autograd-trained critics.

Unlike TorchRL's ``TD0Estimator``, which detaches V̂(x'), the loss keeps the gradient
through both V̂(x) and V̂(x'): Baird's residual gradient. The analytic linear update
(:func:`learners.critics.residual_gradient_step`) is its closed form for V̂ = φᵀw.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.objectives import LossModule


class ResidualGradientLoss(LossModule):
    """loss_critic = Σ_b ½ δ_b² with δ = r + γV̂(x')(1 − terminated) − V̂(x) (eq. 5–7).

    The sum over the batch keeps each member's gradient its own (members have their own
    weights). ``value_network`` reads the keys it declares and writes ``state_value``.
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys the loss reads; change them with ``set_keys``."""

        value: str = "state_value"
        reward: str = "reward"
        terminated: str = "terminated"

    default_keys = _AcceptedKeys

    def __init__(self, value_network: TensorDictModuleBase, gamma: float):
        super().__init__()
        self.value_network = value_network
        self.gamma = gamma

    def _value(self, td: TensorDictBase) -> torch.Tensor:
        out = self.value_network(td.select(*self.value_network.in_keys).copy())
        return out.get(self.tensor_keys.value).reshape(td.batch_size)

    def td_error(self, value: torch.Tensor, next_value: torch.Tensor, reward: torch.Tensor,
                 terminated: torch.Tensor) -> torch.Tensor:  # fmt: skip
        """δ = r + γV̂(x')(1 − terminated) − V̂(x), with the gradient through both values: the
        loss is ``0.5 * δ.square().sum()``. For callers that evaluate the value network
        themselves (the MLP actor-critic's per-robot gradients); :meth:`forward` uses it."""
        return reward + self.gamma * next_value * (~terminated) - value

    def value_grads(self, delta: torch.Tensor, terminated: torch.Tensor):
        """(∂½δ²/∂V̂(x), ∂½δ²/∂V̂(x')) = (−δ, γδ(1 − terminated)): the residual gradient at
        both values, for callers that backpropagate it through the value network themselves."""
        return -delta, (self.gamma * delta) * (~terminated)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """Write ``loss_critic`` and the (detached) ``td_error``."""
        nxt = tensordict.get("next")
        value = self._value(tensordict)
        next_value = self._value(nxt)  # not detached: the residual gradient flows through V̂(x')
        terminated = nxt.get(self.tensor_keys.terminated).reshape(value.shape)
        reward = nxt.get(self.tensor_keys.reward).reshape(value.shape)
        delta = self.td_error(value, next_value, reward, terminated)
        return TensorDict(
            {"loss_critic": 0.5 * delta.square().sum(), "td_error": delta.detach()}, batch_size=[]
        )

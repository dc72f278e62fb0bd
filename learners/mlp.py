"""B independent multilayer perceptrons evaluated as one batched product per layer.

Layer l of member b maps h [in] to act(h W_b + c_b) with W_b [in, out]; all members run in
one ``torch.baddbmm`` per layer. Member b's initial weights come from its own generator,
seeded from its own seed, so they do not depend on the batch the member runs in.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import torch
from tensordict.nn.utils import mappings
from torch import nn
from torch.nn import functional as F

from framework.seeding import member_generator

ACTIVATIONS: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {
    "tanh": torch.tanh,
    "relu": F.relu,
    "elu": F.elu,
    "silu": F.silu,
    "softplus": F.softplus,
}
"""Hidden-layer activation by config name."""
ACTIVATION_GRADS: dict[str, Callable[..., torch.Tensor]] = {
    "tanh": lambda g, z, h: torch.ops.aten.tanh_backward(g, h),
    "relu": lambda g, z, h: torch.ops.aten.threshold_backward(g, h, 0),
    "elu": lambda g, z, h: torch.ops.aten.elu_backward(g, 1.0, 1, 1, False, z),
    "silu": lambda g, z, h: torch.ops.aten.silu_backward(g, z),
    "softplus": lambda g, z, h: torch.ops.aten.softplus_backward(g, z, 1, 20),
}
"""(∂L/∂h, z, h = act(z)) → ∂L/∂z for each activation: the kernels its autograd uses."""


class BatchedMLP(nn.Module):
    """B independent MLPs: [B, in] → [B, out], weights [B, fan_in, fan_out] per layer.

    Initialisation per member and layer: W, c ~ U(−1/√fan_in, 1/√fan_in) (as ``nn.Linear``);
    ``zero_output`` sets the last layer to 0, so the net starts at 0 everywhere, like the
    paper's zero weights.
    """

    def __init__(
        self,
        seeds: Sequence[int],
        sizes: Sequence[int],
        activation: str = "tanh",
        stream: int = 0,
        zero_output: bool = False,
        dtype: torch.dtype = torch.float64,
    ):
        super().__init__()
        if len(sizes) < 2:
            raise ValueError(f"sizes={list(sizes)}: need at least [in, out]")
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation={activation!r}; allowed: {', '.join(ACTIVATIONS)}")
        self.sizes, self.activation = list(sizes), activation
        self._act = ACTIVATIONS[activation]
        gens = [member_generator(s, stream) for s in seeds]
        self.weights, self.biases = nn.ParameterList(), nn.ParameterList()
        for layer, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:])):
            bound = 0.0 if zero_output and layer == len(sizes) - 2 else 1.0 / math.sqrt(fan_in)
            w, c = [], []
            for g in gens:  # once at construction: member b's numbers come from its own stream
                w.append(torch.rand(fan_in, fan_out, generator=g, dtype=dtype))
                c.append(torch.rand(1, fan_out, generator=g, dtype=dtype))
            self.weights.append(nn.Parameter(torch.stack(w).mul_(2 * bound).sub_(bound)))
            self.biases.append(nn.Parameter(torch.stack(c).mul_(2 * bound).sub_(bound)))

    @property
    def batch_size(self) -> int:
        """B, the number of members."""
        return self.weights[0].shape[0]

    def layers(self) -> list[tuple[nn.Parameter, nn.Parameter]]:
        """[(W_l, c_l)] for every layer, read off the ParameterLists' own dicts (their
        item-by-item indexing costs more than a layer's product at a few rows)."""
        weights, biases = self.weights._parameters, self.biases._parameters
        if len(weights) < len(self.sizes) - 1:  # swapped in as plain attributes (TorchRL's
            # losses call a net on other weights with to_module(preserve_module_state=False))
            n = range(len(self.sizes) - 1)
            return [(getattr(self.weights, str(i)), getattr(self.biases, str(i))) for i in n]
        return list(zip(weights.values(), biases.values()))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """[B, in] → [B, out] (or [B, …, in] → [B, …, out]); member b's rows through its net."""
        h = x.unsqueeze(-2) if x.dim() == 2 else x.reshape(x.shape[0], -1, x.shape[-1])
        h = self.taped(h)[0]
        return h.squeeze(-2) if x.dim() == 2 else h.reshape(*x.shape[:-1], h.shape[-1])

    def taped(self, x: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor], list[torch.Tensor]]:
        """(net(x), each layer's input h_l, each layer's output z_l) for rows x [B, R, in]:
        what :meth:`row_grads` differentiates through (it needs no autograd record)."""
        inputs, outputs = [], []
        h, layers = x, self.layers()
        for w, c in layers:
            inputs.append(h)
            h = torch.baddbmm(c, h, w)
            outputs.append(h)
            if len(outputs) < len(layers):
                h = self._act(h)
        return h, inputs, outputs

    def row_grads(self, inputs, outputs, grad: torch.Tensor) -> list[torch.Tensor]:
        """Every row's own ∂L/∂z_l [B, R, out_l] for each layer, given ∂L/∂net(x) [B, R, out]
        (L a sum of per-row terms), by backpropagation through :meth:`taped`'s record with
        autograd's derivative kernels (the derivatives ``torch.autograd.grad`` takes).

        A row's gradient of layer l's weights is then h_l ⊗ ∂L/∂z_l (see :func:`row_sums`,
        :func:`row_norms2`): no copy of the weights per row.
        """
        act_grad, grads = ACTIVATION_GRADS[self.activation], [grad]
        for layer, (w, _) in reversed(list(enumerate(self.layers()))[1:]):
            g = torch.bmm(grads[0], w.mT)  # ∂L/∂h_layer
            grads.insert(0, act_grad(g, outputs[layer - 1], inputs[layer]))
        return grads


def row_sums(inputs, grads, scale: torch.Tensor, into=None, alpha: float = 1.0):
    """Σ_i s_i (h_i ⊗ g_i, g_i) over each member's rows i, per layer: the weight and bias
    gradients [B, in, out], [B, 1, out] of a loss whose rows' gradients ∂/∂z_l are ``grads``
    (from :meth:`BatchedMLP.row_grads`), each row weighted by ``scale`` [B, R]; in the order
    of the net's parameters (weights, then biases). With ``into`` (tensors of those shapes,
    the parameters) ``alpha`` times the sums is added to them in place instead."""
    rows, cols, sums = scale.unsqueeze(-1), scale.unsqueeze(1), []
    for layer, (h, g) in enumerate(zip(inputs, grads)):
        if into is None:
            sums.append((torch.bmm(h.mT, g * rows), torch.bmm(cols, g)))
        else:
            into[layer].baddbmm_(h.mT, g * rows, alpha=alpha)
            into[len(inputs) + layer].baddbmm_(cols, g, alpha=alpha)
    return [w for w, _ in sums] + [c for _, c in sums]


def row_norms2(inputs: list[torch.Tensor], grads: list[torch.Tensor], group: int) -> torch.Tensor:
    """‖Σ_{i∈G} (h_i ⊗ g_i, g_i)‖² over all layers [B·R/group]: the squared gradient norm of
    each group G of ``group`` consecutive rows (a robot's rows), from the rows' Gram matrices,
    Σ_{i,j∈G} (h_i·h_j + 1)(g_i·g_j), without forming the per-group gradients.

    The layers' [group, group] terms are added one after the other, then summed (as in
    :func:`member_norm`, no sum over a dim whose size depends on B).
    """
    total = None
    for h, g in zip(inputs, grads):
        h = h.reshape(-1, group, h.shape[-1])
        g = g.reshape(-1, group, g.shape[-1])
        gg = torch.bmm(g, g.mT)
        term = torch.addcmul(gg, gg, torch.bmm(h, h.mT))  # (h_i·h_j + 1)(g_i·g_j)
        total = term if total is None else total.add_(term)
    return total.sum((1, 2))


class ValueNet(nn.Module):
    """V̂(x) [B] = MLP((x − x_c) / obs_scale): the critic, one net per member."""

    def __init__(self, mlp: BatchedMLP, obs_scale: torch.Tensor, obs_center: torch.Tensor):
        super().__init__()
        self.mlp, self.obs_scale, self.obs_center = mlp, obs_scale, obs_center

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        """[B, obs_dim] → [B]."""
        return self.mlp((observation - self.obs_center) / self.obs_scale).squeeze(-1)


def member_norm(tensors: list[torch.Tensor]) -> torch.Tensor:
    """‖(t_1[b], t_2[b], …)‖ [B]: each member's norm over all its tensors.

    The tensors' squared norms are added one after the other, not by a reduction over a
    stacked dim, whose order of summation would depend on B.
    """
    total = tensors[0].flatten(1).square().sum(1)
    for t in tensors[1:]:
        total = total + t.flatten(1).square().sum(1)
    return total.sqrt()


class MemberScale(nn.Module):
    """loc → (loc, σ): one learned σ per member and joint, whatever the state.

    TorchRL's ``AddStateIndependentNormalScale`` with a scale per member: its scale shape must
    be loc's trailing dims, which would share one σ among the members.
    """

    def __init__(self, members: int, nu: int, mapping: str):
        super().__init__()
        self.scale = nn.Parameter(torch.zeros(members, nu, dtype=torch.float64))
        self.mapping = mappings(mapping)

    def forward(self, loc: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """loc [B, …, nu] → (loc, σ_b broadcast to loc's shape)."""
        scale = self.mapping(self.scale).view(loc.shape[0], *[1] * (loc.dim() - 2), -1)
        return loc, scale.expand_as(loc)

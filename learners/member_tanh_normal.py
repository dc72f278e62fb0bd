"""TorchRL's TanhNormal, its reparametrised draw taken on a given ε: each member's own noise.

``TanhNormal.rsample_and_log_prob`` draws ε from torch's global generator, so the members of
one batch would share a random stream, and a member's numbers would depend on the batch it runs
in. :func:`rsample_and_log_prob` is the same computation on a given ε (tested equal to
TorchRL's on the ε the global generator gives); :class:`MemberTanhNormal` is TanhNormal with
its ε from a member-wise source, for the losses (SACLoss) that draw through the distribution.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torchrl.modules import TanhNormal


def rsample_and_log_prob(dist: TanhNormal, eps: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(ã, log π(ã|x)) at ã = T(loc + scale·ε), T TanhNormal's transform (tanh, then the affine
    map onto low … high): TorchRL's ``rsample_and_log_prob`` with ε given, scored at the exact
    pre-tanh value."""
    pre = dist.loc + eps * dist.scale  # torch's Normal.rsample, on the given ε
    transform = dist.transforms[0]
    sample = transform(pre)
    ladj = transform.log_abs_det_jacobian(pre, sample).sum(-1)
    return sample, dist.base_dist.log_prob(pre) - ladj


class MemberTanhNormal(TanhNormal):
    """TanhNormal whose reparametrised draws take ε from ``noise(shape)``: [B, …, nu] with member
    b's rows from its own generator. ``noise`` None: TorchRL's own draw."""

    def __init__(self, loc, scale, noise: Callable[[torch.Size], torch.Tensor] | None = None,
                 **kwargs):  # fmt: skip
        super().__init__(loc, scale, **kwargs)
        self.noise = noise

    def rsample_and_log_prob(self, sample_shape=()) -> tuple[torch.Tensor, torch.Tensor]:
        """ã ~ π(·|x) on the members' own ε, and its log-probability."""
        if self.noise is None or len(sample_shape):
            return super().rsample_and_log_prob(sample_shape)
        return rsample_and_log_prob(self, self.noise(self.loc.shape))

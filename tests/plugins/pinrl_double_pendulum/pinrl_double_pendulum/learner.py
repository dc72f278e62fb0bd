"""A PD controller as a pinrl learner plugin (``pinrl.learners`` entry point ``pd_hold``).

It learns nothing: it shows the smallest object the trainer accepts as a learner.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from framework.learner import EnvInfo, Learner, LearnerConfig


@dataclass
class PDHoldConfig(LearnerConfig):
    """u = −kp q − kd v around q = 0, clipped to the torque bound."""

    name: str = "pd_hold"
    kp: float = 2.0
    """Proportional gain in N·m/rad."""
    kd: float = 0.05
    """Derivative gain in N·m·s/rad."""


class PDHold(Learner):
    """Holds q = 0 with a fixed PD law; V̂, δ and σ are reported as 0."""

    config_class = PDHoldConfig

    def __init__(self, cfg: PDHoldConfig, env: EnvInfo):
        super().__init__(cfg, env)
        self.nv = env.action_dim

    def policy(self, obs: torch.Tensor) -> torch.Tensor:
        """u = −kp q − kd v, within ±action_max."""
        q, v = obs[..., : self.nv], obs[..., self.nv :]
        u = -self.cfg.kp * q - self.cfg.kd * v
        return torch.clamp(u, -self.env_info.action_max, self.env_info.action_max)

    def act(self, td: TensorDictBase) -> TensorDictBase:
        """Write the PD torque and zero learner signals."""
        u = self.policy(td["observation"])
        zero = torch.zeros(u.shape[0], dtype=u.dtype)
        td.update({"action": u, "noise": torch.zeros_like(u), "state_value": zero,
                   "noise_std": zero})  # fmt: skip
        return td

    def update(self, td: TensorDictBase) -> TensorDictBase:
        """Nothing to learn; δ = 0."""
        td.set("td_error", torch.zeros(td.batch_size[0], dtype=torch.float64))
        return td

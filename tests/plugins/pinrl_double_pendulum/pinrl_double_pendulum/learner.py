"""A PD controller as a pinrl learner plugin (``pinrl.learners`` entry point ``pd_hold``).

It learns nothing: it shows the smallest object the trainer accepts as a learner, and the
one hook ``pinrl-export`` asks for (``export_policy``), with a C form.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from framework.control.c_source import ExportInfo, c_double, c_header
from framework.learner import EnvInfo, ExportedPolicy, Learner, LearnerConfig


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

    def export_policy(self, member: int, limit: torch.Tensor) -> PDPolicy:
        """The PD law as a module (every member has the same one)."""
        return PDPolicy(
            self.cfg.kp, self.cfg.kd, self.nv, torch.minimum(limit, self.env_info.action_max)
        )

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


class PDPolicy(ExportedPolicy):
    """u = clip(−kp q − kd v, ±limit): the standalone module ``pinrl-export`` writes."""

    def __init__(self, kp: float, kd: float, nv: int, limit: torch.Tensor):
        super().__init__()
        self.kp, self.kd, self.nv = float(kp), float(kd), nv
        self.register_buffer("limit", limit.to(torch.float64).clone())

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Torque [N, nv] for obs [N, 2·nv]."""
        u = -self.kp * obs[:, : self.nv] - self.kd * obs[:, self.nv :]
        return torch.maximum(torch.minimum(u, self.limit), -self.limit)

    def c_sources(self, info: ExportInfo) -> dict[str, str]:
        """``pinrl_policy.h`` and ``pinrl_policy.c``."""
        nv, limits = self.nv, self.limit.tolist()
        doc = (
            f" *   torque[i] = clip(-kp obs[i] - kd obs[{nv} + i]), kp = {self.kp}, kd = {self.kd}"
        )
        header, signature = c_header(info, 2 * nv, nv, limits, doc)
        bounds = ", ".join(c_double(x) for x in limits)
        source = f"""#include "pinrl_policy.h"

static const double limit[{nv}] = {{{bounds}}};

{signature}
{{
    int i;
    for (i = 0; i < {nv}; ++i) {{
        double u = -{c_double(self.kp)} * obs[i] - {c_double(self.kd)} * obs[{nv} + i];
        torque[i] = u > limit[i] ? limit[i] : (u < -limit[i] ? -limit[i] : u);
    }}
}}
"""
        return {"pinrl_policy.h": header, "pinrl_policy.c": source}

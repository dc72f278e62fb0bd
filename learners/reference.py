"""The model-based swing-up reference as a learner: energy shaping with an LQR catch.

``learner=reference`` runs :class:`~framework.control.energy.EnergySwingUp` (the robot's own
gains, ``robot.swingup.reference_*``) for every member and robot, learning nothing: it is to the
swing-up tasks what ``learner=lqr`` is to the balance tasks, a row of the results table beside
the learners.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from framework.learner import LEARNERS, EnvInfo, Learner, LearnerConfig


@dataclass
class ReferenceConfig(LearnerConfig):
    """No fields: the gains are the robot's (``robot.swingup.reference_gain``, ``_kp``, ``_kd``)."""

    name: str = "reference"


@LEARNERS.register("reference")
class Reference(Learner):
    """u = the energy swing-up's command; the same controller for every member."""

    config_class = ReferenceConfig
    pools_envs = True
    without_autograd = True

    def __init__(self, cfg: ReferenceConfig, env: EnvInfo):
        super().__init__(cfg, env)
        self.controller = None  # set by bind (it needs the robot)

    def bind(self, env) -> Reference:
        """The robot's energy reference (ConfigError naming robot.task on a balance task)."""
        from framework.control.energy import EnergySwingUp

        self.controller = EnergySwingUp(env.robot, env.dt)
        return self

    def policy(self, obs: torch.Tensor) -> torch.Tensor:
        """The reference's command [B, …, nu] (no noise)."""
        return self.controller(obs)

    def act(self, td: TensorDictBase) -> TensorDictBase:
        """``action`` = the reference's command; zero value, noise and σ."""
        u = self.controller(td.get("observation"))
        zeros = torch.zeros(len(u), dtype=torch.float64)
        td.update({"action": u, "noise": torch.zeros_like(u), "state_value": zeros,
                   "noise_std": zeros.clone()})  # fmt: skip
        return td

    def update(self, td: TensorDictBase) -> TensorDictBase:
        """Nothing to learn: ``td_error`` = 0."""
        td.set("td_error", torch.zeros(td.batch_size[0], dtype=torch.float64))
        return td

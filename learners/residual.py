"""Residual learning on a model-based prior (Johannink et al. 2019): u = u_LQR(x) + learned.

With ``action_offset: lqr`` a learner adds its torque to the robot's LQR law
u_LQR(x) = u_eq − K(x − x_eq) (discrete LQR, Q = I, R = I, at the control period:
:func:`framework.control.lqr.lqr_law`), or to the softened law u_eq + clip(−diag(g) K δx, ±c)
(framework/control/softened.py) with ``prior_gain_scale`` g and ``prior_clip`` c. The learned
part starts at 0, so at the start the learner *is* that law, and it only ever learns a
correction. A result that uses it uses the robot's model.
"""

from __future__ import annotations

import torch
from torch import nn

from framework.configuration import ConfigurationSpace
from framework.control.linearize import state_offset
from framework.control.lqr import commanded, lqr_law
from framework.control.softened import clipped, correction_bound, softened_gain
from framework.errors import ConfigError


class LQROffset(nn.Module):
    """u_LQR(x) [..., nu] for obs [..., nq + nv]; derived from the model, so not checkpointed."""

    def __init__(self, robot, dt: float, field: str = "learner.action_offset",
                 gain_scale: list[float] | None = None,
                 clip: list[float] | None = None):  # fmt: skip
        """``gain_scale`` g and ``clip`` c (one per actuator, > 0; None: 1 and no clip) soften
        the law to u_eq + clip(−diag(g) K δx, ±c)."""
        super().__init__()
        try:
            k, x_eq, u_eq = lqr_law(robot, dt)
        except ValueError as exc:
            raise ConfigError(field, "lqr", f"none or equilibrium: robot {robot.cfg.name!r} has "
                              f"no LQR prior: {exc}") from exc  # fmt: skip
        k = softened_gain(k, gain_scale, "learner.prior_gain_scale")
        self.bound = correction_bound(clip, k.shape[0], "learner.prior_clip")
        self.register_buffer("gain", torch.from_numpy(k), persistent=False)
        self.register_buffer("x_eq", torch.from_numpy(x_eq), persistent=False)
        self.register_buffer("u_eq", torch.from_numpy(u_eq), persistent=False)
        self.space = ConfigurationSpace(robot.model)
        self.robot = robot  # a task's commands move the set point (control/lqr.commanded)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """u_eq − K δx (clipped to ±c where softened), δx = (q ⊖ q_eq, v − v_eq) (x − x_eq
        when q is in a vector space)."""
        x, x_eq, u_eq = commanded(self.robot, obs, self.x_eq, self.u_eq)
        return u_eq + clipped(-state_offset(self.space, x, x_eq) @ self.gain.T, self.bound)

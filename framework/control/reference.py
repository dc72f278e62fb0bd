"""The LQR reference in every run's figures: a model-based controller on the same robot.

The robot is linearised at its equilibrium (Pinocchio ABA derivatives), the discrete LQR
gain (Q = I, R = I) is applied from the run's initial state for the run's length, on the
same Pinocchio dynamics and integrator, with the torque clipped to the effort limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from framework.control.lqr import lqr_controller
from framework.control.rollout import closed_loop
from framework.env import PinocchioEnv


@dataclass
class Reference:
    """A closed-loop LQR trajectory: x_k and u_k for k = 0 … S−1, and its failure steps."""

    obs: np.ndarray
    u: np.ndarray
    failure_steps: list[int]
    gain: np.ndarray


def lqr_reference(env: PinocchioEnv, steps: int) -> Reference | None:
    """LQR closed loop of ``env.robot`` for ``steps`` control periods; None if no LQR exists."""
    controller = lqr_controller(env.robot, env.dt)
    if controller is None:
        return None
    one = PinocchioEnv(env.robot, 1, env.dt, env.integrator, env.substeps)
    roll = closed_loop(one, controller, one.q_init, one.v_init, steps, reinit=True)
    t = roll.trajectory(0)
    obs = env.robot.observation(t.q[:-1], t.v[:-1]).numpy()
    return Reference(obs, t.u.numpy(), t.failure_steps, controller.gain)

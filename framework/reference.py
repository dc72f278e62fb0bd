"""The LQR reference in every run's figures: a model-based controller on the same robot.

The robot is linearised at its equilibrium (Pinocchio ABA derivatives), the discrete LQR
gain (Q = I, R = I) is applied from the run's initial state for the run's length, on the
same Pinocchio dynamics and integrator, with the torque clipped to the effort limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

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
    from framework.linearize import linearize
    from learners.lqr import RiccatiError, lqr_gain

    robot = env.robot
    try:
        lin = linearize(robot, dt=env.dt)
        nx, nu = lin.B.shape
        k, _ = lqr_gain(lin, np.eye(nx), np.eye(nu), discrete=True)
    except (RiccatiError, ValueError, np.linalg.LinAlgError):
        return None
    one = PinocchioEnv(robot, 1, env.dt, env.integrator, env.substeps)
    gain, x_eq, u_eq = torch.from_numpy(k), torch.from_numpy(lin.x_eq), torch.from_numpy(lin.tau_eq)
    q, v = one.q_init.clone(), one.v_init.clone()
    obs = np.empty((steps, one.obs_dim))
    u = np.empty((steps, nu))
    failures = []
    for i in range(steps):
        x = robot.observation(q, v)
        tau = torch.clamp(u_eq - (x - x_eq) @ gain.T, -one.tau_max, one.tau_max)
        obs[i], u[i] = x[0].numpy(), tau[0].numpy()
        q, v, _, failed = one.transition(q, v, tau)
        if bool(failed[0]):
            failures.append(i)
            q, v = one.reinit(q, v, failed)
    return Reference(obs, u, failures, k)

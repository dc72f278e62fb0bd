"""The model-based reference: the LQR in every run's figures, and the evaluation's controller
(:func:`reference_controller`) beside the learned one.

The robot is linearised at its equilibrium (Pinocchio ABA derivatives), the discrete LQR
gain (Q = I, R = I) is applied from the run's initial state for the run's length, on the
same Pinocchio dynamics and integrator, with the torque clipped to the effort limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from framework.control.lqr import lqr_controller
from framework.control.rollout import Controller, closed_loop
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


def reference_controller(robot, dt: float) -> tuple[str, Controller | None]:
    """(name, controller) of the robot's model-based reference: the energy swing-up for a task
    with a goal region (``reference``), else the LQR (``lqr``; None if it has none)."""
    if robot.goal_seconds is not None:
        from framework.control.energy import EnergySwingUp

        return "reference", EnergySwingUp(robot, dt)
    return "lqr", lqr_controller(robot, dt)

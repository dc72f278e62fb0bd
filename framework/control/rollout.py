"""The one closed-loop rollout: N robots driven by a controller, no learning, no noise.

Evaluation, ``pinrl-disturbance``, the LQR reference of the figures, animation and the export
checks all drive robots through :func:`closed_loop`. A failure either re-initialises the
robot, as in training (``reinit=True``), or ends it: a robot that failed is held at its last
state for the rest of the rollout, so N robots of which some failed stay one batched env.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from framework.env import PinocchioEnv

Controller = Callable[[torch.Tensor], torch.Tensor]
"""obs [N, obs_dim] float64 → torque [N, nu] float64."""


@dataclass
class Trajectory:
    """One robot's closed loop: S control steps of dt."""

    dt: float
    q: torch.Tensor
    """[S + 1, nq] state before each step (the last: after the last step)."""
    v: torch.Tensor
    """[S + 1, nv]."""
    u: torch.Tensor
    """[S, nu] torque applied over each step (after the env's clip)."""
    failure_steps: list[int]
    """Steps k whose next state failed (x_{k+1} is then the re-initial state, or held)."""

    @property
    def times(self) -> np.ndarray:
        """t_k = k·dt of the S + 1 states, s."""
        return np.arange(len(self.q)) * self.dt


@dataclass
class Rollout:
    """N robots' closed loops; q, v, u are None when the rollout was not recorded."""

    dt: float
    first_failure: torch.Tensor
    """[N] the first step whose next state failed, −1 if none did."""
    q_last: torch.Tensor
    """[N, nq] each robot's state at the end: after the last step, or (``reinit`` False) the
    state it was held at when it failed."""
    v_last: torch.Tensor
    """[N, nv]."""
    q: torch.Tensor | None = None
    """[S + 1, N, nq]."""
    v: torch.Tensor | None = None
    """[S + 1, N, nv]."""
    u: torch.Tensor | None = None
    """[S, N, nu] torque after the env's clip."""
    failed: torch.Tensor | None = None
    """[S, N] bool: step k's next state failed."""
    last_outside: torch.Tensor | None = None
    """[N] (unrecorded rollouts of a robot with a :meth:`~framework.robot.Robot.goal`) the last
    step whose next state was outside the goal region, −1 if none was."""
    effort: torch.Tensor | None = None
    """[N] (unrecorded rollouts) Σ_k mean_j |u_kj| over the steps simulated."""

    @property
    def held(self) -> torch.Tensor:
        """Bool [N]: the robot never failed."""
        return self.first_failure < 0

    def trajectory(self, n: int) -> Trajectory:
        """Robot n's recorded closed loop."""
        if self.q is None:
            raise ValueError("this rollout was not recorded (record=False)")
        steps = self.failed[:, n].nonzero().flatten().tolist()
        return Trajectory(self.dt, self.q[:, n], self.v[:, n], self.u[:, n], steps)


def closed_loop(
    env: PinocchioEnv,
    controller: Controller,
    q0: torch.Tensor,
    v0: torch.Tensor,
    steps: int,
    reinit: bool = False,
    record: bool = True,
    push: tuple[int, torch.Tensor] | None = None,
    after_failure: int | None = None,
) -> Rollout:
    """Drive env's N robots from (q0, v0) [N, nq], [N, nv] with ``controller`` for ``steps``.

    A non-finite state or torque, or an acceleration over the env's bound, counts as a failure.
    Without ``record`` (and ``reinit``) only ``first_failure`` is kept, and only the robots
    that have not failed yet are simulated: the controller still sees all N (the failed ones
    at their last state), the physics runs on the live ones, and the loop ends once none is.

    To watch a failure (``pinrl-animate``): ``push`` = (k, p) gives every robot the
    generalized impulse p [nv] N·m·s over step k, as the force p/dt added to its torque (so a
    contact takes its share, as it would of a shove); ``after_failure`` = P
    (with ``reinit`` False) neither holds nor resets a robot that failed: the physics and the
    controller go on without the failure test (a foot is seen to tip, the robot to fall)
    until P steps after the first failure, or a non-finite state, ends the loop.
    """
    if not (record or reinit) and push is None and after_failure is None:
        return _until_failure(env, controller, q0, v0, steps)
    n = env.batch_size[0]
    q, v = q0.clone(), v0.clone()
    first = torch.full((n,), -1, dtype=torch.long)
    qs, vs, us, fs = [q], [v], [], []
    end = steps
    with torch.no_grad():
        for k in range(steps):
            u = torch.as_tensor(controller(env.observe(q, v)), dtype=torch.float64)
            u = torch.maximum(torch.minimum(u.reshape(n, env.nu), env.tau_max), -env.tau_max)
            kick = None
            if push is not None and k == push[0]:
                kick = np.broadcast_to(push[1].numpy() / env.dt, (n, env.nv))
            q_next, v_next, _, failed = env.transition(q, v, u, reward=False, external=kick)
            failed = failed | env.diverged(v, u, q_next, v_next)
            if after_failure is not None:  # only the first failure counts; the physics goes on
                finite = torch.isfinite(torch.cat((u, q_next, v_next), -1)).all(-1)
                if not finite.all():
                    break
                failed = failed & (first < 0)
                if failed.any() and (first < 0).all():
                    end = min(steps, k + 1 + after_failure)
            first = torch.where(failed & (first < 0), k, first)
            if reinit:
                q, v = env.reinit(q_next, v_next, failed)
            elif after_failure is not None:
                q, v = q_next, v_next
            else:  # a robot that failed (now or before) stays where it was
                stop = (first >= 0)[:, None]
                q, v = torch.where(stop, q, q_next), torch.where(stop, v, v_next)
            if record:
                qs.append(q), vs.append(v), us.append(u), fs.append(failed)
            if k + 1 >= end:
                break
    if not record:
        return Rollout(env.dt, first, q, v)
    return Rollout(env.dt, first, q, v, torch.stack(qs), torch.stack(vs), torch.stack(us),
                   torch.stack(fs))  # fmt: skip


def _until_failure(env: PinocchioEnv, controller: Controller, q0, v0, steps: int) -> Rollout:
    """:func:`closed_loop` without recording: the first failure step of each robot."""
    n, robot = env.batch_size[0], env.robot
    q, v = q0.clone(), v0.clone()
    first = torch.full((n,), -1, dtype=torch.long)
    goal = robot.goal(q, v) is not None
    outside = torch.full((n,), -1, dtype=torch.long) if goal else None
    effort = torch.zeros(n, dtype=torch.float64)
    live = torch.arange(n)
    with torch.no_grad():
        for k in range(steps):
            u = torch.as_tensor(controller(env.observe(q, v)), dtype=torch.float64)
            u = u.reshape(n, env.nu)[live]
            u = torch.maximum(torch.minimum(u, env.tau_max), -env.tau_max)
            effort[live] += u.abs().mean(-1)
            ql, vl = q[live], v[live]
            q_next, v_next, _, failed = env.transition(ql, vl, u, reward=False, rows=live.numpy())
            failed = failed | env.diverged(vl, u, q_next, v_next)
            first[live[failed]] = k
            ok = ~failed
            if goal:
                outside[live[ok & ~robot.goal(q_next, v_next)]] = k
            q[live[ok]], v[live[ok]] = q_next[ok], v_next[ok]
            live = live[ok]
            if len(live) == 0:
                break
    return Rollout(env.dt, first, q, v, last_outside=outside, effort=effort)

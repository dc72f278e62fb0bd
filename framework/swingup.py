"""The swing-up task: from hanging, or anywhere on the circle, to upright and held there.

A robot offers it by a subclass that mixes in :class:`SwingUp` before the balance robot and is
registered with :func:`framework.tasks.task`::

    @task(Pendulum, "swingup")
    class PendulumSwingUp(SwingUp, Pendulum):
        def height(self, q): ...

``robot.task=swingup`` then builds the subclass. Its hooks replace the balance task's:

- the angles of the revolute joints *wrap*: they are observed as (cos θ, sin θ), as
  Gymnasium's Pendulum-v1 observes its angle, and the state (q, v) is otherwise unchanged;
- the start (and re-initial) state is *hanging*: the potential minimum of Pinocchio's
  ``computePotentialEnergy`` over the wrapped angles ∈ {0, π} offsets from upright, at rest;
  ``starts.mode=uniform`` draws over the whole circle (:meth:`SwingUp.start_box`);
- the reward is r = h(q) − c Σ θ̇², h ∈ [0, 1] the potential energy normalised between hanging
  (0) and upright (1) (:meth:`SwingUp.height`, written per robot and tested against Pinocchio's);
- the *upright region* (:meth:`SwingUp.goal`): every wrapped angle within
  ``swingup.upright_angle`` of upright, every wrapped rate within ``swingup.upright_rate``. The
  evaluation holds a start if the robot is in it from ``swingup.reach_seconds`` to the end;
- a failure is only what the robot adds (e.g. the cart leaving its track), and divergence.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pinocchio as pin
import torch

from framework.errors import ConfigError
from framework.robot import Robot
from framework.tasks import SwingUpConfig

REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")
"""Pinocchio's one-angle joints with a bounded q: the joints whose angle wraps in a swing-up."""


def wrapped_joints(model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    """(configuration indices, velocity indices) of the model's revolute joints' angles."""
    iq, iv = [], []
    for j in range(1, model.njoints):
        if model.joints[j].shortname() in REVOLUTE:
            iq.append(model.joints[j].idx_q), iv.append(model.joints[j].idx_v)
    return np.array(iq, dtype=np.int64), np.array(iv, dtype=np.int64)


def wrap(angle: torch.Tensor) -> torch.Tensor:
    """The angle in [−π, π)."""
    return torch.remainder(angle + math.pi, 2 * math.pi) - math.pi


def potential(model: pin.Model, q: np.ndarray) -> float:
    """Pinocchio's potential energy at q (J)."""
    return float(pin.computePotentialEnergy(model, model.createData(), np.asarray(q, float)))


class SwingUp(Robot):
    """Mixin of the swing-up task (module doc); mix it in before the balance robot."""

    def __init__(self, cfg):
        super().__init__(cfg)
        self.swingup: SwingUpConfig = cfg.swingup
        self.swingup.validate()
        self.wrapped_q, self.wrapped_v = wrapped_joints(self.model)
        if len(self.wrapped_q) == 0:
            raise ConfigError("robot.task", "swingup", f"a robot with a revolute joint "
                              f"({cfg.name} has none)")  # fmt: skip
        self.q_up = torch.as_tensor(np.asarray(self.equilibrium()[0]), dtype=torch.float64)
        self.q_hanging, self.potential_range = self._hanging()
        self.task_tolerance = self.swingup.upright_angle
        self.goal_seconds = self.swingup.reach_seconds
        self.episode_seconds = self.swingup.episode_seconds

    def _hanging(self) -> tuple[torch.Tensor, tuple[float, float]]:
        """The potential minimum over the wrapped angles' {0, π} offsets from upright, and
        (P_hanging, P_upright)."""
        best, p_up = None, potential(self.model, self.q_up.numpy())
        for flips in itertools.product((0.0, math.pi), repeat=len(self.wrapped_q)):
            q = self.q_up.clone()
            q[self.wrapped_q] += torch.tensor(flips, dtype=torch.float64)
            p = potential(self.model, q.numpy())
            if best is None or p < best[1] - 1e-12:
                best = (q, p)
        if not best[1] < p_up - 1e-9:
            raise ConfigError("robot.task", "swingup", f"a robot whose upright equilibrium is "
                              f"above its hanging state ({self.cfg.name}: P is "
                              f"{p_up:g} J at both)")  # fmt: skip
        return wrap(best[0]), (best[1], p_up)

    # --- the task -----------------------------------------------------------------------
    def initial_state(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Hanging at rest."""
        return self.q_hanging.clone(), torch.zeros(self.model.nv, dtype=torch.float64)

    def reinit_state(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Hanging at rest (the start)."""
        return self.initial_state()

    def start_box(self) -> tuple[list[float], list[float]]:
        """The whole circle on each wrapped angle, ±``swingup.start_rate`` on its rate; the
        balance task's box on the other entries (e.g. the cart's position and speed)."""
        low, high = (list(b) for b in super().start_box())
        nv = self.model.nv
        for i in self.wrapped_v.tolist():
            low[i], high[i] = -math.pi, math.pi
            low[nv + i], high[nv + i] = -self.swingup.start_rate, self.swingup.start_rate
        return low, high

    def height(self, q: torch.Tensor) -> torch.Tensor:
        """h(q) [B] = (P(q) − P_hanging)/(P_upright − P_hanging): 0 hanging, 1 upright, in
        closed form per robot (its test compares it with Pinocchio's potential energy)."""
        raise NotImplementedError

    def reward(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """r = h(q) − c Σ θ̇² over the wrapped joints."""
        rates = v[:, self.wrapped_v]
        return self.height(q) - self.swingup.rate_cost * rates.square().sum(-1)

    def failure(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """Nothing fails by its angle; a robot adds its own limits (the cart's track)."""
        return torch.zeros(q.shape[0], dtype=torch.bool)

    def goal(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """Bool [B]: in the upright region (module doc)."""
        angle = wrap(q[:, self.wrapped_q] - self.q_up[self.wrapped_q]).abs()
        rate = v[:, self.wrapped_v].abs()
        s = self.swingup
        return (angle <= s.upright_angle).all(-1) & (rate <= s.upright_rate).all(-1)

    def observation(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """x = q with each wrapped angle θ replaced by (cos θ, sin θ), then v."""
        parts, last = [], 0
        for i in self.wrapped_q.tolist():
            parts += [q[:, last:i], torch.cos(q[:, i : i + 1]), torch.sin(q[:, i : i + 1])]
            last = i + 1
        return torch.cat((*parts, q[:, last:], v), -1)

    def state_from_observation(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(q, v) of an observation, each wrapped angle atan2(sin, cos) ∈ (−π, π]."""
        nq, cols, k = self.model.nq, [], 0
        wrapped = set(self.wrapped_q.tolist())
        for i in range(nq):
            if i in wrapped:
                cols.append(torch.atan2(x[:, k + 1], x[:, k]))
                k += 2
            else:
                cols.append(x[:, k])
                k += 1
        return torch.stack(cols, -1), x[:, k:]

    def task_error(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """The largest wrapped angle's distance from upright (rad)."""
        return wrap(q[:, self.wrapped_q] - self.q_up[self.wrapped_q]).abs().amax(-1)

    def state_names(self) -> list[str]:
        """The balance task's names, each wrapped angle's as cos_<name>, sin_<name>."""
        names = super().state_names()
        nq, out = self.model.nq, []
        for i, name in enumerate(names[:nq]):
            out += [f"cos_{name}", f"sin_{name}"] if i in set(self.wrapped_q.tolist()) else [name]
        return out + names[nq:]

    def offset_names(self) -> list[str]:
        """The balance task's names: the box is over the angles themselves, not cos and sin."""
        return super().state_names()

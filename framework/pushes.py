"""The pushes members get while they learn (``pushes``): random impulses at random times.

A push comes at random times (a Poisson process of ``rate`` per s per robot) and is one of:

- a generalized impulse p [nv] (``at: null``), each entry uniform in [−size, size]; it changes
  the velocity by Δv = M(q)⁻¹p between two control steps, after the learner's update: the
  learner learns from the transition its action caused, and the next step starts from the
  pushed state;
- a horizontal push p at a point (``at: JOINT``, or ``JOINT:com``), p_x (and p_y on a robot
  that moves sideways) uniform in [−size, size] N·s. It acts through the physics as the
  generalized force Jᵀp / dt over the control period it is drawn in, J the point's linear
  Jacobian at the equilibrium (as ``pinrl-disturbance --push-at`` pushes): on a robot that
  stands on the ground the contact takes its share, where an instantaneous M⁻¹Jᵀp would
  throw a free foot.

Every draw of member i comes from its own generators, seeded from ``seed + i``, so a member
does not depend on the batch it runs in (as its exploration noise does not).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import torch

from framework.dynamics import inverse_mass
from framework.errors import ConfigError
from framework.robot import dof_names
from framework.seeding import row_generators

PUSH_STREAM = 12
"""Stream number mixed into a member's seed (:func:`~framework.seeding.member_generator`)."""


@dataclass
class PushConfig:
    """Random pushes while the members learn (off by default)."""

    rate: float = 0.0
    """Expected pushes per simulated second per member (a Poisson process); 0: none."""
    size: list[float] = field(default_factory=lambda: [0.0])
    """Bound of each impulse entry: N·m·s (revolute) or N·s per joint, p_j ~ U(−size, size),
    one number for every joint or one per joint; with ``at``, N·s per horizontal axis (one
    number, or one per axis: x, then y)."""
    at: str | None = None
    """null: p is a generalized impulse; a joint's name (``JOINT:com``: the CoM of the body it
    carries): a horizontal push at that point, through the physics over one control period."""
    until: float = 1.0
    """The fraction of the run after which no robot is pushed (e.g. 0.5 with a learner that
    explores for the first half: the deployed half, which the success rule counts, runs
    unpushed)."""

    def validate(self) -> None:
        """Refuse negative or non-finite rates and sizes, and an ``until`` outside [0, 1]."""
        if not (isinstance(self.rate, float | int) and math.isfinite(self.rate) and self.rate >= 0):
            raise ConfigError("pushes.rate", self.rate, "a finite number of pushes per s ≥ 0")
        sizes = list(self.size)
        if not sizes or not all(math.isfinite(s) and s >= 0 for s in sizes):
            raise ConfigError("pushes.size", self.size, "finite numbers ≥ 0 (N·m·s)")
        if not (isinstance(self.until, int | float) and 0 <= self.until <= 1):
            raise ConfigError("pushes.until", self.until, "a fraction in [0, 1]")


def point_impulses(model: pin.Model, q: np.ndarray, at: str) -> tuple[np.ndarray, list[str]]:
    """(Jᵀe [D, nv], axis names): the generalized impulse of a unit horizontal push along x,
    then y, at ``at`` (a joint's origin, or ``JOINT:com`` the CoM of the body it carries) at
    configuration q; axes that move nothing (y on a planar robot) are left out. Raises
    ValueError naming the joints for an unknown point."""
    name, _, where = at.partition(":")
    if not model.existJointName(name) or where not in ("", "com"):
        raise ValueError(f"a joint, or JOINT:com, of {', '.join(list(model.names)[1:])}")
    j = model.getJointId(name)
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    jac = pin.getJointJacobian(model, data, j, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    jac = np.asarray(jac).reshape(6, model.nv)  # [6] where nv = 1
    r = data.oMi[j].rotation @ model.inertias[j].lever if where == "com" else np.zeros(3)
    linear = jac[:3] - np.cross(r, jac[3:].T).T  # v_point = v_o + ω × r = J_lin − [r]× J_ang
    axes = [a for a in (0, 1) if np.abs(linear[a]).max() > 0]
    return linear[axes], ["xy"[a] for a in axes]


class Pushes:
    """Per member and control step, the push p it gets (mostly 0), drawn in chunks: [nv] (a
    generalized impulse) or, with ``at``, [D] (N·s along the horizontal axes)."""

    def __init__(self, cfg: PushConfig, model: pin.Model, seeds: list[int], dt: float,
                 num_envs: int = 1, chunk: int = 1024, q_eq: np.ndarray | None = None):  # fmt: skip
        cfg.validate()
        self.cfg, self.model, self.chunk, self.dt = cfg, model, chunk, dt
        self.through_physics = cfg.at is not None
        """With ``at``: p acts as the force Jᵀp / dt in its period (:meth:`force`)."""
        if self.through_physics:
            if q_eq is None:
                raise ValueError("pushes.at needs the robot's equilibrium q_eq (its Jacobian's q)")
            try:
                basis, axes = point_impulses(model, np.asarray(q_eq, dtype=np.float64), cfg.at)
            except ValueError as exc:
                raise ConfigError("pushes.at", cfg.at, str(exc)) from None
            self._basis = torch.from_numpy(basis)  # [D, nv]
            self.names = [f"push_{a}" for a in axes]
        else:
            self.names = [f"push_{d}" for d in dof_names(model).tolist()]
        width = len(self.names)  # the log's columns of p: per velocity dof, or per axis with at
        sizes = list(cfg.size)
        if len(sizes) not in (1, width):
            raise ConfigError("pushes.size", cfg.size, f"one number or {width} numbers ≥ 0")
        self.size = torch.tensor(sizes, dtype=torch.float64).expand(width).clone()
        self.probability = 1.0 - math.exp(-cfg.rate * dt)  # P(≥ 1 event of the process in dt)
        self.active = cfg.rate > 0 and bool((self.size > 0).any())
        self.num_envs, self.generators = num_envs, []
        rows = len(seeds) * num_envs
        # the table of draws only where pushes are on (off: one row of zeros per robot)
        self._table = torch.zeros(rows, chunk if self.active else 1, width, dtype=torch.float64)
        self._pos = chunk
        self._data = model.createData()
        self.reseed(seeds)

    def reseed(self, seeds: list[int]) -> None:
        """Member i's pushes are drawn from seed ``seeds[i]`` from now on (no-op when off)."""
        if self.active:
            self.generators = row_generators(list(seeds), self.num_envs, PUSH_STREAM)
            self._pos = self.chunk

    def _refill(self) -> None:
        for i, g in enumerate(self.generators):
            hit = torch.rand(self.chunk, 1, generator=g, dtype=torch.float64) < self.probability
            p = 2 * torch.rand(self.chunk, len(self.size), generator=g, dtype=torch.float64) - 1
            self._table[i] = torch.where(hit, p * self.size, 0.0)
        self._pos = 0

    def next(self) -> torch.Tensor:
        """The pushes p [B, nv] (or [B, D] with ``at``) of this control step (zeros when off)."""
        if not self.active:
            return self._table[:, 0]
        if self._pos == self.chunk:
            self._refill()
        self._pos += 1
        return self._table[:, self._pos - 1]

    def force(self, p: torch.Tensor) -> np.ndarray:
        """With ``at``: the generalized force Jᵀp / dt [B, nv] of p [B, D] (N·s) over a period."""
        return (p @ self._basis).numpy() / self.dt

    def apply(self, q: torch.Tensor, v: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
        """v + M(q)⁻¹p for the members with p ≠ 0 (a generalized impulse changes v by M⁻¹p)."""
        hit = (p != 0).any(-1).nonzero().flatten().tolist()
        if not hit:
            return v
        v = v.clone()
        for i in hit:
            minv = inverse_mass(self.model, self._data, q[i].numpy())
            v[i] += torch.from_numpy(minv @ p[i].numpy())
        return v

    def state_dict(self) -> dict:
        """Generator states, table and position (a resumed run draws the same pushes)."""
        table = self._table.clone() if self.active else None
        return {"generators": [g.get_state() for g in self.generators], "pos": self._pos,
                "table": table}  # fmt: skip

    def load_state_dict(self, state: dict) -> None:
        """Inverse of :meth:`state_dict`."""
        for g, s in zip(self.generators, state["generators"]):
            g.set_state(s)
        self._pos = state["pos"]
        if self.active:
            self._table.copy_(state["table"])

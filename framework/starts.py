"""Where members start and are re-initialised, and the pushes they get while they learn.

The paper starts and re-initialises every run at one state, [x, ẋ] = [0.011, 0.001], so the
learner only ever sees the states that one start leads to. Two config fields widen that:

- ``starts``: ``fixed`` (the robot's initial / re-initial state, the paper's), ``uniform``
  over a box of offsets (δq, δv) around the robot's equilibrium, or ``gaussian`` around it;
- ``pushes``: a generalized impulse p at random times (a Poisson process of ``rate`` per s),
  each entry uniform in [−size, size]; it changes the velocity by Δv = M(q)⁻¹p between two
  control steps, after the learner's update: the learner learns from the transition its action
  caused, and the next step starts from the pushed state.

Every draw of member i comes from its own generators, seeded from ``seed + i``, so a member
does not depend on the batch it runs in (as its exploration noise does not).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import torch

from framework.commands import command_box
from framework.configuration import ConfigurationSpace
from framework.dynamics import inverse_mass
from framework.errors import ConfigError
from framework.seeding import row_generators

START_MODES = ("fixed", "uniform", "gaussian")
START_STREAM, PUSH_STREAM = 11, 12
"""Stream numbers mixed into a member's seed (:func:`~framework.seeding.member_generator`)."""
MAX_REDRAWS = 100
"""A drawn start that already fails is drawn again, at most this many times."""


@dataclass
class StartConfig:
    """Where each member starts and is re-initialised after a failure."""

    mode: str = "fixed"
    """fixed: the robot's initial and re-initial state (the paper's); uniform: over the box
    low … high; gaussian: N(0, std²) per entry; both as offsets (δq, δv) from the equilibrium."""
    low: list[float] | None = None
    """Lower corner of the box of offsets (δq, δv) [nq + nv]; null: the robot's start box."""
    high: list[float] | None = None
    """Upper corner of the box; null: the robot's start box."""
    std: list[float] | None = None
    """Standard deviations (gaussian) [nq + nv]; null: half of the box's half-widths."""
    every: float | None = None
    """Each robot starts again (from a new start) this many s after its start: a truncation,
    not a failure, so a balance learner meets many starts; null: the task's own time limit (a
    swing-up's), or none (a balancing robot runs until it fails)."""
    every_until: float = 1.0
    """With ``every``: the fraction of the run from which robots no longer start again on time
    (e.g. 0.5 with a learner that explores for the first half: the deployed half runs on)."""

    def validate(self) -> None:
        """Refuse an unknown mode and a time limit ≤ 0 (the box is checked against the robot in
        :func:`box`)."""
        if self.mode not in START_MODES:
            raise ConfigError("starts.mode", self.mode, ", ".join(START_MODES))
        t = self.every
        if t is not None and not (isinstance(t, int | float) and math.isfinite(t) and t > 0):
            raise ConfigError("starts.every", t, "a finite number of seconds > 0, or null")
        if not (isinstance(self.every_until, int | float) and 0 <= self.every_until <= 1):
            raise ConfigError("starts.every_until", self.every_until, "a fraction in [0, 1]")


@dataclass
class PushConfig:
    """Random pushes while the members learn (off by default)."""

    rate: float = 0.0
    """Expected pushes per simulated second per member (a Poisson process); 0: none."""
    size: list[float] = field(default_factory=lambda: [0.0])
    """Bound of each impulse entry, N·m·s (revolute) or N·s per joint: p_j ~ U(−size, size);
    one number for every joint, or one per joint."""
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


def state_vector(value, n: int, field: str, allowed: str) -> torch.Tensor:
    """``value`` as a float64 vector of length n (raises ConfigError naming ``field``)."""
    t = torch.as_tensor(np.asarray(value, dtype=np.float64)).reshape(-1)
    if t.numel() != n or not torch.isfinite(t).all():
        raise ConfigError(field, list(value) if value is not None else value, allowed)
    return t


def box(robot, low, high, field: str) -> tuple[torch.Tensor, torch.Tensor]:
    """The box of offsets (low, high) [2 nv] (δq in the tangent space, then δv): the given
    corners or the robot's start box."""
    n = 2 * robot.model.nv
    default_low, default_high = robot.start_box()
    allowed = f"{n} finite numbers (δq then δv of {robot.cfg.name}), or null"
    lo = state_vector(default_low if low is None else low, n, f"{field}.low", allowed)
    hi = state_vector(default_high if high is None else high, n, f"{field}.high", allowed)
    if not (hi >= lo).all():
        raise ConfigError(f"{field}.high", hi.tolist(), f"each ≥ the matching {field}.low")
    return lo, hi


def observation_scale(robot) -> tuple[torch.Tensor, torch.Tensor]:
    """(centre, scale) [d] of a learner's input normalisation (x − centre)/scale: the
    equilibrium's observation (then the command box's middle and half-widths, where the task
    has commands), scaled by the start box's half-widths where the observation is
    x = (q, v); entries the box does not span (leg_stand's foot: its start is at rest, flat) and
    a swing-up's cos/sin are left as they are (scale 1). A swing-up's rates (its last nv
    entries) take the box's velocity half-widths."""
    q, v = equilibrium_state(robot)
    centre = robot.observation(q[None], v[None])[0]
    lo, hi = box(robot, None, None, "robot.start_box")
    half = (hi - lo) / 2
    half = torch.where(half > 0, half, torch.ones_like(half))
    scale = torch.ones_like(centre)
    if half.shape == centre.shape:
        scale.copy_(half)
    else:  # (…, cos θ, sin θ, …, v): its rates by the box's, the rest as they are
        scale[-len(v) :].copy_(half[len(v) :])
    commands = command_box(robot)
    if commands is None:
        return centre, scale
    c_lo, c_hi = commands
    c_half = (c_hi - c_lo) / 2  # a command over its box's half-widths (1 where it is fixed)
    c_half = torch.where(c_half > 0, c_half, torch.ones_like(c_half))
    return torch.cat((centre, (c_lo + c_hi) / 2)), torch.cat((scale, c_half))


def offset_state(robot, space: ConfigurationSpace, offset: torch.Tensor) -> torch.Tensor:
    """x = (q_eq ⊕ δq, v_eq + δv) [..., nq + nv] for offsets (δq, δv) [..., 2 nv] from the
    robot's equilibrium (q_eq + δq where q is in a vector space)."""
    q_eq, v_eq = equilibrium_state(robot)
    if space.vector_space:
        return torch.cat((q_eq, v_eq)) + offset
    nv = space.nv
    flat = offset.reshape(-1, 2 * nv).numpy()
    q = space.integrate(np.tile(q_eq.numpy(), (len(flat), 1)), flat[:, :nv])
    x = np.concatenate((q, v_eq.numpy() + flat[:, nv:]), -1)
    return torch.from_numpy(x).reshape(*offset.shape[:-1], -1)


def equilibrium_state(robot) -> tuple[torch.Tensor, torch.Tensor]:
    """(q_eq [nq], v_eq [nv]) of ``robot.equilibrium()`` as float64 tensors."""
    q, v, *_ = robot.equilibrium()
    f64 = torch.float64
    return torch.as_tensor(np.asarray(q), dtype=f64), torch.as_tensor(np.asarray(v), dtype=f64)


class StartDistribution:
    """Initial and re-initial states of B members: fixed, or drawn per member (see module doc)."""

    def __init__(self, cfg: StartConfig, robot, seeds: list[int], num_envs: int = 1):
        cfg.validate()
        self.cfg, self.robot, self.seeds, self.num_envs = cfg, robot, list(seeds), num_envs
        self.nq, b = robot.model.nq, len(self.seeds) * num_envs
        q0, v0 = robot.initial_state()
        self.q_init, self.v_init = q0.expand(b, -1), v0.expand(b, -1)
        qr, vr = robot.reinit_state()
        self.q_reinit, self.v_reinit = qr.expand(b, -1), vr.expand(b, -1)
        if cfg.mode == "fixed":
            self.generators = []
            return
        self.low, self.high = box(robot, cfg.low, cfg.high, "starts")
        n = len(self.low)
        std = (self.high - self.low) / 4 if cfg.std is None else cfg.std
        self.std = state_vector(std, n, "starts.std", f"{n} finite numbers ≥ 0, or null")
        if (self.std < 0).any():
            raise ConfigError("starts.std", self.std.tolist(), f"{n} finite numbers ≥ 0, or null")
        self.space = ConfigurationSpace(robot.model)
        self.reseed(self.seeds)
        state = self.generators[0].get_state()
        self.draw(0)  # a box whose every start already fails is refused before the run
        self.generators[0].set_state(state)

    def reseed(self, seeds: list[int]) -> None:
        """Member i draws from seed ``seeds[i]`` from now on (TorchRL's ``set_seed``, Gymnasium's
        ``reset(seed=)``); fixed starts draw nothing."""
        if len(seeds) != len(self.seeds):
            raise ValueError(f"{len(seeds)} seeds for {len(self.seeds)} members")
        self.seeds = list(seeds)
        if self.cfg.mode != "fixed":
            self.generators = row_generators(self.seeds, self.num_envs, START_STREAM)

    def draw(self, member: int) -> torch.Tensor:
        """One start x = (q, v) [nq + nv] of ``member``, redrawn while it already fails."""
        g, lo, hi = self.generators[member], self.low, self.high
        for _ in range(MAX_REDRAWS):
            if self.cfg.mode == "uniform":
                x = lo + (hi - lo) * torch.rand(len(lo), generator=g, dtype=torch.float64)
            else:
                x = self.std * torch.randn(len(lo), generator=g, dtype=torch.float64)
            x = offset_state(self.robot, self.space, x)
            q, v = x[None, : self.nq], x[None, self.nq :]
            if not bool(self.robot.failure(q, v)[0]):
                return x
        raise ConfigError(
            "starts", f"{self.cfg.mode} over {lo.tolist()} … {hi.tolist()}",
            f"a start set whose states do not all fail already ({MAX_REDRAWS} draws failed)",
        )  # fmt: skip

    def initial(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(q, v) [B, nq], [B, nv] at step 0."""
        if not self.generators:
            return self.q_init.clone(), self.v_init.clone()
        x = torch.stack([self.draw(i) for i in range(len(self.generators))])
        return x[:, : self.nq].contiguous(), x[:, self.nq :].contiguous()

    def reinit(self, q: torch.Tensor, v: torch.Tensor, mask: torch.Tensor):
        """(q, v) with the members in ``mask`` [B] re-initialised."""
        if not self.generators:  # a selection: numpy on views, a fraction of torch's cost
            m = mask.numpy()[:, None]
            return (torch.from_numpy(np.where(m, self.q_reinit.numpy(), q.numpy())),
                    torch.from_numpy(np.where(m, self.v_reinit.numpy(), v.numpy())))  # fmt: skip
        q, v = q.clone(), v.clone()
        for i in mask.nonzero().flatten().tolist():
            x = self.draw(i)
            q[i], v[i] = x[: self.nq], x[self.nq :]
        return q, v

    def state_dict(self) -> dict:
        """Generator states (a resumed run draws the same starts)."""
        return {"generators": [g.get_state() for g in self.generators]}

    def load_state_dict(self, state: dict) -> None:
        """Inverse of :meth:`state_dict`."""
        for g, s in zip(self.generators, state["generators"]):
            g.set_state(s)


class Pushes:
    """Per member and control step, the impulse p [nv] it gets (mostly 0), drawn in chunks."""

    def __init__(self, cfg: PushConfig, model: pin.Model, seeds: list[int], dt: float,
                 num_envs: int = 1, chunk: int = 1024):  # fmt: skip
        cfg.validate()
        self.cfg, self.model, self.chunk = cfg, model, chunk
        nv = model.nv
        sizes = list(cfg.size)
        if len(sizes) not in (1, nv):
            raise ConfigError("pushes.size", cfg.size, f"one number or {nv} numbers ≥ 0")
        self.size = torch.tensor(sizes, dtype=torch.float64).expand(nv).clone()
        self.probability = 1.0 - math.exp(-cfg.rate * dt)  # P(≥ 1 event of the process in dt)
        self.active = cfg.rate > 0 and bool((self.size > 0).any())
        self.num_envs, self.generators = num_envs, []
        rows = len(seeds) * num_envs
        # the table of draws only where pushes are on (off: one row of zeros per robot)
        self._table = torch.zeros(rows, chunk if self.active else 1, nv, dtype=torch.float64)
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
            p = 2 * torch.rand(self.chunk, self.model.nv, generator=g, dtype=torch.float64) - 1
            self._table[i] = torch.where(hit, p * self.size, 0.0)
        self._pos = 0

    def next(self) -> torch.Tensor:
        """The impulses p [B, nv] of this control step (zeros when pushes are off)."""
        if not self.active:
            return self._table[:, 0]
        if self._pos == self.chunk:
            self._refill()
        self._pos += 1
        return self._table[:, self._pos - 1]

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

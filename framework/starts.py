"""Where members start and are re-initialised (the pushes they get: framework/pushes.py).

The paper starts and re-initialises every run at one state, [x, ẋ] = [0.011, 0.001], so the
learner only ever sees the states that one start leads to. ``starts`` widens that: ``fixed``
(the robot's initial / re-initial state, the paper's), ``uniform`` over a box of offsets
(δq, δv) around the robot's equilibrium, or ``gaussian`` around it.

Every draw of member i comes from its own generators, seeded from ``seed + i``, so a member
does not depend on the batch it runs in (as its exploration noise does not).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from framework.commands import command_box
from framework.configuration import ConfigurationSpace
from framework.errors import ConfigError
from framework.seeding import row_generators

START_MODES = ("fixed", "uniform", "gaussian")
START_STREAM = 11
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

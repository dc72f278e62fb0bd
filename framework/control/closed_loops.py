"""The evaluation's closed loops: many controllers from many starts, in chunks of bounded size.

Each controller runs from its own picks of a
:class:`~framework.evaluation_starts.TestStarts` set, as ``copies`` controllers side by side
(a learner's B members, member-major: member b's rows are contiguous). All controllers'
robots step as one batched env, in chunks of at most :data:`CHUNK_ROBOTS` robots, so memory is
bounded by the chunk and not by B × S: a chunk takes
the next columns of every controller's picks. A small evaluation is one chunk.

Where B × S is large, :func:`member_picks` gives each member its own seeded sample of the box
starts, sized to cost no more robot-steps than the run's loop (``eval.starts_per_member``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields

import torch

from framework.configuration import ConfigurationSpace
from framework.control.linearize import state_offset
from framework.control.rollout import Controller, closed_loop
from framework.env import PinocchioEnv
from framework.evaluation_starts import TestStarts
from framework.learner import Learner
from framework.plant_dynamics import Plants
from framework.seeding import member_generator
from framework.starts import equilibrium_state
from framework.swingup import wrap

CHUNK_ROBOTS = 1 << 16
"""Robots one closed loop of the evaluation simulates at once."""
EVAL_STREAM = 13
"""The member generator stream of a member's sample of test starts."""
PlantsFor = Callable[[list[tuple[Controller, torch.Tensor]]], Plants]
"""A chunk's jobs (controller, [copies, w] start indices) → its robots' plants."""


@dataclass
class Outcome:
    """What each of C controllers did from each of its n starts ([C, n] each)."""

    held: torch.Tensor
    """Bool: did not fail (and, with a goal, was in it from goal_seconds on)."""
    settled: torch.Tensor
    """Bool: held, and ended within the settling tolerance of the equilibrium."""
    reach: torch.Tensor
    """Time to the goal, s (NaN where not held; 0 without a goal)."""
    torque: torch.Tensor
    """Mean |u| over the steps simulated."""

    def row(self, i: int) -> Outcome:
        """Controller i's outcome, [n] each."""
        return Outcome(self.held[i], self.settled[i], self.reach[i], self.torque[i])


def member_controller(learner: Learner) -> Controller:
    """obs [B·n, d] (member-major) → u [B·n, nu]: member b's policy on its n rows."""
    b = learner.env_info.batch_size

    def controller(obs: torch.Tensor) -> torch.Tensor:
        """Each member's deterministic torque at its states."""
        return learner.policy(obs.reshape(b, len(obs) // b, -1)).reshape(len(obs), -1)

    return controller


def evaluation_env(src: PinocchioEnv, n: int, plants: Plants | None = None) -> PinocchioEnv:
    """A batch of ``n`` robots simulated as ``src`` is (same robot, dt, integrator), each on
    its plant of ``plants`` (None: the model)."""
    return PinocchioEnv(src.robot, n, src.dt, src.integrator, src.substeps,
                        max_acceleration=src.max_acceleration, plants=plants)  # fmt: skip


def settle_tolerance(starts: TestStarts, fraction: float) -> torch.Tensor:
    """[2 nv] the largest |δx_i| of a settled end state: ``fraction`` of the box's half-width
    (inf where the box does not span entry i)."""
    half = (starts.box_high - starts.box_low) / 2
    return torch.where(half > 0, fraction * half, torch.inf)


def member_picks(starts: TestStarts, seeds: list[int], n: int) -> torch.Tensor:
    """[B, n + kicks] start indices of each member: every start if ``n`` covers the box, else
    ``n`` box starts drawn without replacement from member b's own generator (its seed's
    :data:`EVAL_STREAM`: the same alone as in a batch), then every kick start."""
    s = len(starts.q)
    box = torch.nonzero(starts.in_box).reshape(-1)
    if n >= len(box):
        return torch.arange(s).expand(len(seeds), s)
    kicks = torch.nonzero(~starts.in_box).reshape(-1)
    rows = []
    for seed in seeds:
        draw = torch.randperm(len(box), generator=member_generator(seed, EVAL_STREAM))[:n]
        rows.append(torch.cat((box[draw.sort().values], kicks)))
    return torch.stack(rows)


def closed_loops(
    env_src: PinocchioEnv,
    controllers: list[tuple[Controller, int]],
    starts: TestStarts,
    seconds: float,
    tolerance: torch.Tensor | None = None,
    picks: list[torch.Tensor] | None = None,
    chunk_robots: int = CHUNK_ROBOTS,
    plants: PlantsFor | None = None,
) -> list[Outcome]:
    """Per (controller, copies): its :class:`Outcome` [copies, n] from the starts ``picks[i]``
    ([copies, n] indices into ``starts``; default every start for every copy): each held for
    ``seconds`` (and, where the robot has a goal, in it from ``robot.goal_seconds`` on), and
    held with every |δx_i| ≤ ``tolerance`` [2 nv] at the end (settled is held where
    ``tolerance`` is None). A controller sees obs [copies · w, d], copy-major, w ≤ n, with
    at most ``chunk_robots`` robots in one closed loop (or one start per copy). ``plants``
    (a perturbed evaluation) gives each chunk's robots their plants.
    """
    s = len(starts.q)
    if picks is None:
        picks = [torch.arange(s).expand(c, s) for _, c in controllers]
    width = max(p.shape[1] for p in picks)
    w = max(1, chunk_robots // sum(c for _, c in controllers))
    parts: list[list[Outcome]] = [[] for _ in controllers]
    for j in range(0, width, w):
        live = [i for i, p in enumerate(picks) if p.shape[1] > j]
        jobs = [(controllers[i][0], picks[i][:, j : j + w]) for i in live]
        for i, out in zip(live, _chunk(env_src, jobs, starts, seconds, tolerance, plants)):
            parts[i].append(out)
    return [Outcome(*(torch.cat([getattr(o, f.name) for o in ps], 1) for f in fields(Outcome)))
            for ps in parts]  # fmt: skip


def _chunk(env_src, jobs, starts, seconds, tolerance, plants=None) -> list[Outcome]:
    """One batched closed loop: job i's controller from the starts of its [copies, w] indices."""
    sizes = [cols.numel() for _, cols in jobs]
    rows = torch.cat([cols.reshape(-1) for _, cols in jobs])
    env = evaluation_env(env_src, len(rows), None if plants is None else plants(jobs))
    steps = max(1, round(seconds / env.dt))
    q0, v0 = starts.q[rows], starts.v[rows]
    if env.commands is not None:  # each start's own command
        env.commands.set(starts.command[rows])

    def controller(obs: torch.Tensor) -> torch.Tensor:
        """Each controller on its own rows."""
        return torch.cat([f(x) for (f, _), x in zip(jobs, obs.split(sizes))])

    roll = closed_loop(env, controller, q0, v0, steps, reinit=False, record=False)
    held, reach = roll.held, torch.zeros(len(roll.held), dtype=torch.float64)
    if roll.last_outside is not None:  # in the goal for good by goal_seconds
        entered = roll.last_outside + 1
        held = held & (entered <= round(env.robot.goal_seconds / env.dt))
        reach = torch.where(held, entered * env.dt, torch.nan)
    settled = held
    if tolerance is not None:
        if env.commands is None:
            x_eq = torch.cat(equilibrium_state(env.robot))
        else:  # each start's set point under its command
            x_eq = env.robot.set_points(env.commands.values)[0]
        end = torch.cat((roll.q_last, roll.v_last), -1)
        offset = state_offset(ConfigurationSpace(env.robot.model), end, x_eq)
        w = env.robot.wrapped_v  # angles that wrap (a swing-up's): their offset mod 2π
        offset[:, w] = wrap(offset[:, w])
        settled = settled & (offset.abs() <= tolerance).all(-1)
    torque = roll.effort / steps
    cols = [x.split(sizes) for x in (held, settled, reach, torque)]
    return [Outcome(*(x[i].reshape(c.shape) for x in cols)) for i, (_, c) in enumerate(jobs)]


def held_from(env_src: PinocchioEnv, controllers: list[tuple[Controller, int]],
              starts: TestStarts, seconds: float) -> list[torch.Tensor]:  # fmt: skip
    """Per (controller, copies): [copies, S] bool, each start held for ``seconds``."""
    return [o.held for o in closed_loops(env_src, controllers, starts, seconds)]

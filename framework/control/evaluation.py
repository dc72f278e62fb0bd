"""The evaluation of a learned controller: the basin it holds, beside the LQR's.

After learning, each member's deterministic policy (:meth:`~framework.learner.Learner.policy`:
no noise, no learning) is run from every start of a fixed set (:func:`framework.starts.test_starts`:
a grid or a seeded sample over a box of offsets around the robot's equilibrium, plus kicks)
for ``eval.seconds``. A start is *held* if the closed loop does not fail within that time; a
held start has *settled* if the closed loop ends near the equilibrium: each entry i of its
offset δx = (q ⊖ q_eq, v − v_eq) within ``eval.settle_fraction`` of the box's half-width,
|δx_i| ≤ f (high_i − low_i) / 2 (entries the box does not span are not tested). A controller
that drifts, or keeps the robot swinging, without failing holds a start but does not settle it.
The horizon must span the robot's own time scale (:mod:`framework.control.horizon`). All B
members × S starts run as one batched env of B·S robots; the LQR reference runs on the same
S starts.

A task with a goal region (:meth:`~framework.robot.Robot.goal`, e.g. the swing-up's upright)
holds a start only if the robot is in the region from ``goal_seconds`` to the end, and its
reference is the energy swing-up (:mod:`framework.control.energy`) instead of the LQR; the
time to the goal is when it entered the region for good.

- ``basin`` (per member): the fraction of the box's starts held;
- ``basin_settled`` (per member): the fraction of the box's starts held and settled;
- ``basin_lqr`` (``basin_reference``): the same for the reference controller (the LQR: Q = I,
  R = I, saturated at the effort limit);
- ``basin_vs_lqr`` (``basin_vs_reference``, per member): the fraction of the reference-held
  starts the policy holds;
- ``time_to_goal`` (goal tasks, per member) and ``time_to_goal_reference``: the median time to
  the goal over the held box starts, s;
- ``torque`` (per member) and ``torque_reference``: the mean |u| over the box's starts and the
  steps simulated;
- ``kick_recovered`` (per member and kick k): every ±k velocity kick from the equilibrium held.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

import torch

from framework.control.closed_loops import (
    Outcome,
    closed_loops,
    member_controller,
    member_picks,
    settle_tolerance,
)
from framework.control.horizon import check_horizon
from framework.control.lqr import lqr_controller
from framework.control.rollout import Controller
from framework.dynamics import MANY_THREADS_FROM
from framework.env import PinocchioEnv
from framework.learner import Learner
from framework.outputs import quantiles
from framework.starts import TestStarts, check_evaluation_size, starts_per_member, test_starts


@dataclass
class Basin:
    """Which test starts each member's policy (and the reference controller) held."""

    starts: TestStarts
    members: Outcome
    """[B, S] each."""
    ref: Outcome | None
    """[S] each; None if the robot has no reference controller."""
    reference: str
    """The reference's name in summary.json: lqr, or reference (the energy swing-up)."""
    kicks: list[float]
    seconds: float
    """The horizon simulated: steps × dt."""
    steps: int
    settle_fraction: float
    goal_seconds: float | None = None
    """A goal task's time by which a start must be in the goal region for good."""
    tested: torch.Tensor | None = None
    """[B, S] bool: the starts each member was tested from (its own sample where B × S is
    large: ``eval.starts_per_member``); None: every member from every start. An untested
    start is not held, and its reach and torque are NaN."""

    def _mean(self, x: torch.Tensor, over: torch.Tensor) -> torch.Tensor:
        """[B] each member's mean of x [B, S] over the starts ``over`` [S] it was tested from
        (NaN for a member tested from none of them)."""
        if self.tested is None:
            return x[:, over].double().mean(-1)
        m = self.tested & over
        return torch.where(m, x.double(), 0.0).sum(-1) / m.sum(-1)

    @property
    def starts_per_member(self) -> int:
        """Box starts each member was tested from."""
        box = int(self.starts.in_box.sum())
        return box if self.tested is None else int((self.tested[0] & self.starts.in_box).sum())

    @property
    def held(self) -> torch.Tensor:
        """[B, S] bool."""
        return self.members.held

    @property
    def settled(self) -> torch.Tensor:
        """[B, S] bool."""
        return self.members.settled

    @property
    def held_lqr(self) -> torch.Tensor | None:
        """[S] bool, the reference's (the LQR's on a balance task)."""
        return None if self.ref is None else self.ref.held

    @property
    def basin(self) -> torch.Tensor:
        """[B] fraction of the box's starts (each member's tested ones) held."""
        return self._mean(self.held, self.starts.in_box)

    @property
    def basin_lqr(self) -> float | None:
        """Fraction of the box's starts the LQR holds."""
        if self.held_lqr is None:
            return None
        return float(self.held_lqr[self.starts.in_box].double().mean())

    @property
    def basin_vs_lqr(self) -> torch.Tensor | None:
        """[B] fraction of the LQR-held box starts (each member's tested ones) that the policy
        holds (None: no LQR, or it holds none; NaN for a member tested from none of them)."""
        if self.held_lqr is None:
            return None
        ref = self.held_lqr & self.starts.in_box
        if not ref.any():
            return None
        return self._mean(self.held, ref)

    @property
    def basin_settled(self) -> torch.Tensor:
        """[B] fraction of the box's starts (each member's tested ones) held and settled."""
        return self._mean(self.settled, self.starts.in_box)

    @property
    def basin_settled_lqr(self) -> float | None:
        """Fraction of the box's starts the reference holds and settles."""
        if self.ref is None:
            return None
        return float(self.ref.settled[self.starts.in_box].double().mean())

    def time_to_goal(self, outcome: Outcome) -> torch.Tensor:
        """[...] the median time to the goal over the held box starts (NaN: none held)."""
        reach = outcome.reach[..., self.starts.in_box]
        return reach.nanmedian(-1).values

    def torque(self, outcome: Outcome) -> torch.Tensor:
        """[...] mean |u| over the box's starts (each member's tested ones)."""
        if outcome is self.members:
            return self._mean(outcome.torque, self.starts.in_box)
        return outcome.torque[..., self.starts.in_box].mean(-1)

    def kick_recovered(self, held: torch.Tensor) -> torch.Tensor:
        """[..., K] bool: every start of kick k (both signs, every joint) held."""
        cols = [held[..., self.starts.kick == k].all(-1) for k in self.kicks]
        return torch.stack(cols, -1) if cols else held[..., :0]

    def summary(self) -> dict:
        """The summary.json fields of the evaluation."""
        vs, ref = self.basin_vs_lqr, self.reference
        kicks = self.kick_recovered(self.held)
        out = {
            "eval_seconds": self.seconds,
            "eval_steps": self.steps,
            "eval_starts": int(self.starts.in_box.sum()),
            "eval_starts_per_member": self.starts_per_member,
            "eval_box_low": self.starts.box_low.tolist(),
            "eval_box_high": self.starts.box_high.tolist(),
            "eval_reference": ref,
            **per_member(self.basin, "basin"),
            f"basin_{ref}": self.basin_lqr,
            **(per_member(vs, f"basin_vs_{ref}") if vs is not None else {f"basin_vs_{ref}": None}),
            "eval_settle_fraction": self.settle_fraction,
            **per_member(self.basin_settled, "basin_settled"),
            f"basin_settled_{ref}": self.basin_settled_lqr,
            **per_member(self.torque(self.members), "torque"),
            f"torque_{ref}": None if self.ref is None else float(self.torque(self.ref)),
            "eval_kicks": list(self.kicks),
            "kick_recovered": kicks.tolist(),
            "kick_recovered_rate": kicks.double().mean(0).tolist(),
        }
        if self.goal_seconds is not None:
            reach = [None if t != t else t for t in self.time_to_goal(self.members).tolist()]
            out["eval_goal_seconds"] = self.goal_seconds
            out["time_to_goal"] = reach
            some = [t for t in reach if t is not None]  # members that held a start
            out.update(quantiles(some, "time_to_goal") if some else
                       {f"time_to_goal_{k}": None for k in ("median", "q10", "q90")})  # fmt: skip
            if self.ref is not None:
                t = float(self.time_to_goal(self.ref))
                out[f"time_to_goal_{ref}"] = None if t != t else t
        if self.ref is not None:
            out[f"kick_recovered_{ref}"] = self.kick_recovered(self.ref.held).tolist()
        return out


def per_member(values: torch.Tensor, name: str) -> dict:
    """``name``: the [B] values as a list (None for NaN: a member tested from none of the
    starts it is the fraction of), and their quantiles over the others (None if none)."""
    listed = [None if x != x else x for x in values.tolist()]
    some = [x for x in listed if x is not None]
    q = quantiles(some, name) if some else {f"{name}_{k}": None for k in ("median", "q10", "q90")}
    return {name: listed, **q}


def evaluate(env: PinocchioEnv, learner: Learner, cfg, lqr: bool = True) -> Basin:
    """Basin of every member of ``learner`` on ``env``'s robot for ``cfg`` (an EvalConfig).

    Raises NotImplementedError if the learner has no deterministic policy.
    """
    info = learner.env_info
    b = info.batch_size
    learner.policy(env.robot.observation(env.q_init[:b], env.v_init[:b]))  # raises if none
    steps, loop = check_horizon(cfg.seconds, env.robot, env.dt), info.steps * info.num_envs
    check_evaluation_size(cfg, env.robot, b + int(lqr))
    starts = test_starts(cfg, env.robot)
    n = starts_per_member(cfg, b, int(starts.in_box.sum()), steps, loop)
    picks = member_picks(starts, info.seeds, n)
    return _basin(env, [(member_controller(learner), b)], starts, cfg, lqr, picks)


def evaluate_controllers(env: PinocchioEnv, controllers: list[Controller], cfg,
                         lqr: bool = True) -> Basin:  # fmt: skip
    """Basin of B deterministic controllers, one per member (e.g. another library's learned
    policies, obs [S, d] → u [S, nu]), from the same starts as :func:`evaluate`'s."""
    check_evaluation_size(cfg, env.robot, len(controllers) + int(lqr))
    starts = test_starts(cfg, env.robot)
    return _basin(env, [(c, 1) for c in controllers], starts, cfg, lqr)


def _basin(env, controllers: list[tuple[Controller, int]], starts, cfg, lqr: bool,
           picks: torch.Tensor | None = None) -> Basin:  # fmt: skip
    """Run the members' controllers (from their ``picks`` [B, n] of ``starts``, else every
    one) and the LQR reference (from every start) as one batch, in chunks (ConfigError naming
    eval.seconds if the horizon is too short for the robot)."""
    steps = check_horizon(cfg.seconds, env.robot, env.dt)
    b, s = sum(c for _, c in controllers), len(starts.q)
    name, reference = reference_controller(env.robot, env.dt) if lqr else ("lqr", None)
    every = [torch.arange(s).expand(c, s) for _, c in controllers] if picks is None else [picks]
    if reference is not None:
        controllers, every = [*controllers, (reference, 1)], [*every, torch.arange(s)[None]]
    threads = torch.get_num_threads()
    if b * s < MANY_THREADS_FROM:  # small ops: waking a passive OpenMP team costs more
        torch.set_num_threads(1)
    try:
        tolerance = settle_tolerance(starts, cfg.settle_fraction)
        runs = closed_loops(env, controllers, starts, steps * env.dt, tolerance, every)
    finally:
        torch.set_num_threads(threads)
    ref = runs.pop().row(0) if reference is not None else None
    members = Outcome(*(torch.cat([getattr(o, f.name) for o in runs]) for f in fields(Outcome)))
    tested = None
    if picks is not None and picks.shape[1] < s:  # each member's own sample: scatter to [B, S]
        members, tested = _scatter(members, picks, s), torch.zeros(b, s, dtype=torch.bool)
        tested.scatter_(1, picks, True)
    return Basin(starts, members, ref, name, list(cfg.kicks), round(steps * env.dt, 9), steps,
                 float(cfg.settle_fraction), env.robot.goal_seconds, tested)  # fmt: skip


def _scatter(outcome: Outcome, picks: torch.Tensor, s: int) -> Outcome:
    """The [B, n] outcome from starts ``picks`` as [B, S]: untested starts not held, NaN."""

    def put(x: torch.Tensor, fill) -> torch.Tensor:
        out = torch.full((len(picks), s), fill, dtype=x.dtype)
        return out.scatter_(1, picks, x)

    return Outcome(put(outcome.held, False), put(outcome.settled, False),
                   put(outcome.reach, torch.nan), put(outcome.torque, torch.nan))  # fmt: skip


def reference_controller(robot, dt: float) -> tuple[str, Controller | None]:
    """(name, controller) of the robot's model-based reference: the energy swing-up for a task
    with a goal region (``reference``), else the LQR (``lqr``; None if it has none)."""
    if robot.goal_seconds is not None:
        from framework.control.energy import EnergySwingUp

        return "reference", EnergySwingUp(robot, dt)
    return "lqr", lqr_controller(robot, dt)


def evaluate_run(result, figures: Path | None = None) -> dict:
    """The evaluation's summary fields of a finished run (``result``: a RunResult), and
    ``figures/basin.png`` if ``figures`` is a folder; {} if ``eval.enabled`` is false or the
    learner has no deterministic policy (``eval_skipped`` then says why)."""
    cfg = result.cfg.eval
    if not cfg.enabled:
        return {}
    try:
        basin = evaluate(result.env, result.learner, cfg)
    except NotImplementedError as exc:
        return {"eval_skipped": str(exc)}
    if figures is not None:
        from framework.control.basin_plot import basin_figure

        basin_figure(basin, result.env.robot.offset_names(), figures / "basin.png")
    return basin.summary()

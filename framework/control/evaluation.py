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

from framework.configuration import ConfigurationSpace
from framework.control.horizon import check_horizon
from framework.control.linearize import state_offset
from framework.control.lqr import lqr_controller
from framework.control.rollout import Controller, closed_loop
from framework.dynamics import MANY_THREADS_FROM
from framework.env import PinocchioEnv
from framework.learner import Learner
from framework.outputs import quantiles
from framework.starts import TestStarts, check_evaluation_size, equilibrium_state, test_starts
from framework.swingup import wrap


@dataclass
class Outcome:
    """What each of C controllers did from each of S starts ([C, S] each)."""

    held: torch.Tensor
    """Bool: did not fail (and, with a goal, was in it from goal_seconds on)."""
    settled: torch.Tensor
    """Bool: held, and ended within the settling tolerance of the equilibrium."""
    reach: torch.Tensor
    """Time to the goal, s (NaN where not held; 0 without a goal)."""
    torque: torch.Tensor
    """Mean |u| over the steps simulated."""

    def row(self, i: int) -> Outcome:
        """Controller i's outcome, [S] each."""
        return Outcome(self.held[i], self.settled[i], self.reach[i], self.torque[i])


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
        """[B] fraction of the box's starts held."""
        box = self.starts.in_box
        return self.held[:, box].double().mean(-1)

    @property
    def basin_lqr(self) -> float | None:
        """Fraction of the box's starts the LQR holds."""
        if self.held_lqr is None:
            return None
        return float(self.held_lqr[self.starts.in_box].double().mean())

    @property
    def basin_vs_lqr(self) -> torch.Tensor | None:
        """[B] fraction of the LQR-held box starts that the policy holds (None: no LQR, or it
        holds none)."""
        if self.held_lqr is None:
            return None
        ref = self.held_lqr & self.starts.in_box
        if not ref.any():
            return None
        return self.held[:, ref].double().mean(-1)

    @property
    def basin_settled(self) -> torch.Tensor:
        """[B] fraction of the box's starts held and settled."""
        return self.settled[:, self.starts.in_box].double().mean(-1)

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
        """[...] mean |u| over the box's starts."""
        return outcome.torque[..., self.starts.in_box].mean(-1)

    def kick_recovered(self, held: torch.Tensor) -> torch.Tensor:
        """[..., K] bool: every start of kick k (both signs, every joint) held."""
        cols = [held[..., self.starts.kick == k].all(-1) for k in self.kicks]
        return torch.stack(cols, -1) if cols else held[..., :0]

    def summary(self) -> dict:
        """The summary.json fields of the evaluation."""
        basin, vs, ref = self.basin.tolist(), self.basin_vs_lqr, self.reference
        settled = self.basin_settled.tolist()
        kicks = self.kick_recovered(self.held)
        torque = self.torque(self.members).tolist()
        out = {
            "eval_seconds": self.seconds,
            "eval_steps": self.steps,
            "eval_starts": int(self.starts.in_box.sum()),
            "eval_box_low": self.starts.box_low.tolist(),
            "eval_box_high": self.starts.box_high.tolist(),
            "eval_reference": ref,
            "basin": basin,
            **quantiles(basin, "basin"),
            f"basin_{ref}": self.basin_lqr,
            f"basin_vs_{ref}": None if vs is None else vs.tolist(),
            **(quantiles(vs.tolist(), f"basin_vs_{ref}") if vs is not None else {}),
            "eval_settle_fraction": self.settle_fraction,
            "basin_settled": settled,
            **quantiles(settled, "basin_settled"),
            f"basin_settled_{ref}": self.basin_settled_lqr,
            "torque": torque,
            **quantiles(torque, "torque"),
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


def member_controller(learner: Learner, num_starts: int) -> Controller:
    """obs [B·S, d] (member-major) → u [B·S, nu]: member b's policy on its S rows."""
    b = learner.env_info.batch_size

    def controller(obs: torch.Tensor) -> torch.Tensor:
        """Each member's deterministic torque at its S states."""
        u = learner.policy(obs.reshape(b, num_starts, -1))
        return u.reshape(b * num_starts, -1)

    return controller


def evaluation_env(src: PinocchioEnv, n: int) -> PinocchioEnv:
    """A batch of ``n`` robots simulated as ``src`` is (same robot, dt, integrator)."""
    return PinocchioEnv(src.robot, n, src.dt, src.integrator, src.substeps,
                        max_acceleration=src.max_acceleration)  # fmt: skip


def held_from(env_src: PinocchioEnv, controllers: list[tuple[Controller, int]],
              starts: TestStarts, seconds: float) -> list[torch.Tensor]:  # fmt: skip
    """Per (controller, copies): [copies, S] bool, each start held for ``seconds``."""
    return [o.held for o in closed_loops(env_src, controllers, starts, seconds)]


def settle_tolerance(starts: TestStarts, fraction: float) -> torch.Tensor:
    """[2 nv] the largest |δx_i| of a settled end state: ``fraction`` of the box's half-width
    (inf where the box does not span entry i)."""
    half = (starts.box_high - starts.box_low) / 2
    return torch.where(half > 0, fraction * half, torch.inf)


def closed_loops(
    env_src: PinocchioEnv,
    controllers: list[tuple[Controller, int]],
    starts: TestStarts,
    seconds: float,
    tolerance: torch.Tensor | None = None,
) -> list[Outcome]:
    """Per (controller, copies): its :class:`Outcome` [copies, S]: each start held for
    ``seconds`` (and, where the robot has a goal, in it from ``robot.goal_seconds`` on), and
    held with every |δx_i| ≤ ``tolerance`` [2 nv] at the end (settled is held where
    ``tolerance`` is None).

    All controllers' robots (copies × S each, copy-major) run as one batched env.
    """
    s = len(starts.q)
    sizes = [c * s for _, c in controllers]
    env = evaluation_env(env_src, sum(sizes))
    steps = max(1, round(seconds / env.dt))
    total = sum(c for _, c in controllers)
    q0, v0 = starts.q.repeat(total, 1), starts.v.repeat(total, 1)

    def controller(obs: torch.Tensor) -> torch.Tensor:
        """Each controller on its own rows."""
        parts = obs.split(sizes)
        return torch.cat([f(x) for (f, _), x in zip(controllers, parts)])

    roll = closed_loop(env, controller, q0, v0, steps, reinit=False, record=False)
    held, reach = roll.held, torch.zeros(len(roll.held), dtype=torch.float64)
    if roll.last_outside is not None:  # in the goal for good by goal_seconds
        entered = roll.last_outside + 1
        held = held & (entered <= round(env.robot.goal_seconds / env.dt))
        reach = torch.where(held, entered * env.dt, torch.nan)
    settled = held
    if tolerance is not None:
        x_eq = torch.cat(equilibrium_state(env.robot))
        end = torch.cat((roll.q_last, roll.v_last), -1)
        offset = state_offset(ConfigurationSpace(env.robot.model), end, x_eq)
        w = env.robot.wrapped_v  # angles that wrap (a swing-up's): their offset mod 2π
        offset[:, w] = wrap(offset[:, w])
        settled = settled & (offset.abs() <= tolerance).all(-1)
    torque = roll.effort / steps
    cols = [x.split(sizes) for x in (held, settled, reach, torque)]
    return [Outcome(*(x[i].reshape(c, s) for x in cols)) for i, (_, c) in enumerate(controllers)]


def evaluate(env: PinocchioEnv, learner: Learner, cfg, lqr: bool = True) -> Basin:
    """Basin of every member of ``learner`` on ``env``'s robot for ``cfg`` (an EvalConfig).

    Raises NotImplementedError if the learner has no deterministic policy.
    """
    b = learner.env_info.batch_size
    learner.policy(env.robot.observation(env.q_init[:b], env.v_init[:b]))  # raises if none
    check_evaluation_size(cfg, env.robot, b + int(lqr))
    starts = test_starts(cfg, env.robot)
    return _basin(env, [(member_controller(learner, len(starts.q)), b)], starts, cfg, lqr)


def evaluate_controllers(env: PinocchioEnv, controllers: list[Controller], cfg,
                         lqr: bool = True) -> Basin:  # fmt: skip
    """Basin of B deterministic controllers, one per member (e.g. another library's learned
    policies, obs [S, d] → u [S, nu]), from the same starts as :func:`evaluate`'s."""
    check_evaluation_size(cfg, env.robot, len(controllers) + int(lqr))
    starts = test_starts(cfg, env.robot)
    return _basin(env, [(c, 1) for c in controllers], starts, cfg, lqr)


def _basin(env, controllers: list[tuple[Controller, int]], starts, cfg, lqr: bool) -> Basin:
    """Run the members' controllers (and the LQR reference) from ``starts`` as one batch
    (ConfigError naming eval.seconds if the horizon is too short for the robot)."""
    steps = check_horizon(cfg.seconds, env.robot, env.dt)
    b, s = sum(c for _, c in controllers), len(starts.q)
    name, reference = reference_controller(env.robot, env.dt) if lqr else ("lqr", None)
    if reference is not None:
        controllers = [*controllers, (reference, 1)]
    threads = torch.get_num_threads()
    if b * s < MANY_THREADS_FROM:  # small ops: waking a passive OpenMP team costs more
        torch.set_num_threads(1)
    try:
        tolerance = settle_tolerance(starts, cfg.settle_fraction)
        runs = closed_loops(env, controllers, starts, steps * env.dt, tolerance)
    finally:
        torch.set_num_threads(threads)
    ref = runs.pop().row(0) if reference is not None else None
    members = Outcome(*(torch.cat([getattr(o, f.name) for o in runs]) for f in fields(Outcome)))
    return Basin(starts, members, ref, name, list(cfg.kicks), round(steps * env.dt, 9), steps,
                 float(cfg.settle_fraction), env.robot.goal_seconds)  # fmt: skip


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

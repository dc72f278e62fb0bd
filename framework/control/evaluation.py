"""The evaluation of a learned controller: the basin it holds, beside the LQR's.

After learning, each member's deterministic policy (:meth:`~framework.learner.Learner.policy`:
no noise, no learning) is run from every start of a fixed set
(:func:`framework.evaluation_starts.test_starts`: a grid or a seeded sample over a box of
offsets around the robot's equilibrium, plus kicks) for ``eval.seconds``. A start is *held* if
the closed loop does not fail within that time; a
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

from dataclasses import fields
from pathlib import Path

import torch

from framework.commands import observed
from framework.control.basin import Basin
from framework.control.closed_loops import (
    Outcome,
    closed_loops,
    member_controller,
    member_picks,
    settle_tolerance,
)
from framework.control.horizon import check_horizon
from framework.control.reference import reference_controller
from framework.control.rollout import Controller
from framework.dynamics import MANY_THREADS_FROM
from framework.env import PinocchioEnv
from framework.evaluation_starts import check_evaluation_size, starts_per_member, test_starts
from framework.learner import Learner


def evaluate(env: PinocchioEnv, learner: Learner, cfg, lqr: bool = True) -> Basin:
    """Basin of every member of ``learner`` on ``env``'s robot for ``cfg`` (an EvalConfig).

    Raises NotImplementedError if the learner has no deterministic policy.
    """
    info = learner.env_info
    b = info.batch_size
    learner.policy(observed(env.robot, env.q_init[:b], env.v_init[:b]))  # raises if none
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
    out = basin.summary()
    if cfg.perturb.active:  # the same policies on mismatched plants, beside the nominal LQR
        from framework.control.robustness import perturbed_basin

        out.update(perturbed_basin(result.env, result.learner, cfg).summary())
    return out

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

- ``basin`` (per member): the fraction of the box's starts held;
- ``basin_settled`` (per member): the fraction of the box's starts held and settled;
- ``basin_lqr``: the same for the LQR (Q = I, R = I, saturated at the effort limit);
- ``basin_vs_lqr`` (per member): the fraction of the LQR-held starts the policy holds;
- ``kick_recovered`` (per member and kick k): every ±k velocity kick from the equilibrium held.
"""

from __future__ import annotations

from dataclasses import dataclass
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


@dataclass
class Basin:
    """Which test starts each member's policy (and the LQR) held."""

    starts: TestStarts
    held: torch.Tensor
    """[B, S] bool."""
    held_lqr: torch.Tensor | None
    """[S] bool; None if the robot has no LQR reference."""
    kicks: list[float]
    seconds: float
    """The horizon simulated: steps × dt."""
    steps: int
    settled: torch.Tensor
    """[B, S] bool: held, and ended within the settling tolerance of the equilibrium."""
    settled_lqr: torch.Tensor | None
    settle_fraction: float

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
        """Fraction of the box's starts the LQR holds and settles."""
        if self.settled_lqr is None:
            return None
        return float(self.settled_lqr[self.starts.in_box].double().mean())

    def kick_recovered(self, held: torch.Tensor) -> torch.Tensor:
        """[..., K] bool: every start of kick k (both signs, every joint) held."""
        cols = [held[..., self.starts.kick == k].all(-1) for k in self.kicks]
        return torch.stack(cols, -1) if cols else held[..., :0]

    def summary(self) -> dict:
        """The summary.json fields of the evaluation."""
        basin, vs = self.basin.tolist(), self.basin_vs_lqr
        settled = self.basin_settled.tolist()
        kicks = self.kick_recovered(self.held)
        out = {
            "eval_seconds": self.seconds,
            "eval_steps": self.steps,
            "eval_starts": int(self.starts.in_box.sum()),
            "eval_box_low": self.starts.box_low.tolist(),
            "eval_box_high": self.starts.box_high.tolist(),
            "basin": basin,
            **quantiles(basin, "basin"),
            "basin_lqr": self.basin_lqr,
            "basin_vs_lqr": None if vs is None else vs.tolist(),
            **(quantiles(vs.tolist(), "basin_vs_lqr") if vs is not None else {}),
            "eval_settle_fraction": self.settle_fraction,
            "basin_settled": settled,
            **quantiles(settled, "basin_settled"),
            "basin_settled_lqr": self.basin_settled_lqr,
            "eval_kicks": list(self.kicks),
            "kick_recovered": kicks.tolist(),
            "kick_recovered_rate": kicks.double().mean(0).tolist(),
        }
        if self.held_lqr is not None:
            out["kick_recovered_lqr"] = self.kick_recovered(self.held_lqr).tolist()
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
    return [held for held, _ in closed_loops(env_src, controllers, starts, seconds)]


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
) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """Per (controller, copies): (held, settled) [copies, S] bool: each start held for
    ``seconds``, and held with every |δx_i| ≤ ``tolerance`` [2 nv] at the end (settled is
    held where ``tolerance`` is None).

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
    settled = roll.held
    if tolerance is not None:
        x_eq = torch.cat(equilibrium_state(env.robot))
        end = torch.cat((roll.q_last, roll.v_last), -1)
        offset = state_offset(ConfigurationSpace(env.robot.model), end, x_eq)
        settled = settled & (offset.abs() <= tolerance).all(-1)
    parts = zip(roll.held.split(sizes), settled.split(sizes), controllers)
    return [(h.reshape(c, s), z.reshape(c, s)) for h, z, (_, c) in parts]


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
    reference = lqr_controller(env.robot, env.dt) if lqr else None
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
    ref = runs.pop() if reference is not None else None
    held, settled = (torch.cat(parts) for parts in zip(*runs))
    return Basin(
        starts, held, None if ref is None else ref[0][0], list(cfg.kicks),
        round(steps * env.dt, 9), steps, settled, None if ref is None else ref[1][0],
        float(cfg.settle_fraction),
    )  # fmt: skip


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

        basin_figure(basin, result.env.robot.state_names(), figures / "basin.png")
    return basin.summary()

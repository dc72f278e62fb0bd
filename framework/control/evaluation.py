"""The evaluation of a learned controller: the basin it holds, beside the LQR's.

After learning, each member's deterministic policy (:meth:`~framework.learner.Learner.policy`:
no noise, no learning) is run from every start of a fixed set (:func:`framework.starts.test_starts`:
a grid or a seeded sample over a box of offsets around the robot's equilibrium, plus kicks)
for ``eval.seconds``. A start is *held* if the closed loop does not fail within that time.
All B members × S starts run as one batched env of B·S robots; the LQR reference runs on the
same S starts.

- ``basin`` (per member): the fraction of the box's starts held;
- ``basin_lqr``: the same for the LQR (Q = I, R = I, saturated at the effort limit);
- ``basin_vs_lqr`` (per member): the fraction of the LQR-held starts the policy holds;
- ``kick_recovered`` (per member and kick k): every ±k velocity kick from the equilibrium held.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from framework.control.lqr import lqr_controller
from framework.control.rollout import Controller, closed_loop
from framework.dynamics import MANY_THREADS_FROM
from framework.env import PinocchioEnv
from framework.learner import Learner
from framework.outputs import quantiles
from framework.starts import TestStarts, test_starts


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

    def kick_recovered(self, held: torch.Tensor) -> torch.Tensor:
        """[..., K] bool: every start of kick k (both signs, every joint) held."""
        cols = [held[..., self.starts.kick == k].all(-1) for k in self.kicks]
        return torch.stack(cols, -1) if cols else held[..., :0]

    def summary(self) -> dict:
        """The summary.json fields of the evaluation."""
        basin, vs = self.basin.tolist(), self.basin_vs_lqr
        kicks = self.kick_recovered(self.held)
        out = {
            "eval_seconds": self.seconds,
            "eval_starts": int(self.starts.in_box.sum()),
            "eval_box_low": self.starts.box_low.tolist(),
            "eval_box_high": self.starts.box_high.tolist(),
            "basin": basin,
            **quantiles(basin, "basin"),
            "basin_lqr": self.basin_lqr,
            "basin_vs_lqr": None if vs is None else vs.tolist(),
            **(quantiles(vs.tolist(), "basin_vs_lqr") if vs is not None else {}),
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
    """Per (controller, copies): [copies, S] bool, each start held for ``seconds``.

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
    return [h.reshape(c, s) for h, (_, c) in zip(roll.held.split(sizes), controllers)]


def evaluate(env: PinocchioEnv, learner: Learner, cfg, lqr: bool = True) -> Basin:
    """Basin of every member of ``learner`` on ``env``'s robot for ``cfg`` (an EvalConfig).

    Raises NotImplementedError if the learner has no deterministic policy.
    """
    b = learner.env_info.batch_size
    learner.policy(env.robot.observation(env.q_init[:b], env.v_init[:b]))  # raises if none
    starts = test_starts(cfg, env.robot)
    return _basin(env, [(member_controller(learner, len(starts.q)), b)], starts, cfg, lqr)


def evaluate_controllers(env: PinocchioEnv, controllers: list[Controller], cfg,
                         lqr: bool = True) -> Basin:  # fmt: skip
    """Basin of B deterministic controllers, one per member (e.g. another library's learned
    policies, obs [S, d] → u [S, nu]), from the same starts as :func:`evaluate`'s."""
    starts = test_starts(cfg, env.robot)
    return _basin(env, [(c, 1) for c in controllers], starts, cfg, lqr)


def _basin(env, controllers: list[tuple[Controller, int]], starts, cfg, lqr: bool) -> Basin:
    """Run the members' controllers (and the LQR reference) from ``starts`` as one batch."""
    b, s = sum(c for _, c in controllers), len(starts.q)
    reference = lqr_controller(env.robot, env.dt) if lqr else None
    if reference is not None:
        controllers = [*controllers, (reference, 1)]
    threads = torch.get_num_threads()
    if b * s < MANY_THREADS_FROM:  # small ops: waking a passive OpenMP team costs more
        torch.set_num_threads(1)
    try:
        held = held_from(env, controllers, starts, cfg.seconds)
    finally:
        torch.set_num_threads(threads)
    held_lqr = held[-1][0] if reference is not None else None
    members = torch.cat(held[:-1] if reference is not None else held)
    return Basin(starts, members, held_lqr, list(cfg.kicks), float(cfg.seconds))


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

"""``pinrl-disturbance``: how hard a push the learned controllers recover from (the paper's claim).

Each preset is trained over ``--seeds`` seeds, or ``--runs`` names finished runs (their
checkpoints, nothing retrained); the *learned* seeds are those with no failure in the last half
of the run. Their deterministic policies (no noise, no learning) are then
started at the robot's equilibrium (upright) with a push on one joint at a time, both signs,
and run for ``--horizon`` s on the Pinocchio dynamics; a seed recovers from size k if it fails
after none of them. ``--unit velocity``: the push is a kick Δv = ±k rad/s (for the pendulum,
an impulse of k·m l² N·m·s); ``--unit impulse``: a generalized impulse p = ±k N·m·s on the
joint, Δv = M(q_eq)⁻¹p (the pushes of training, ``pushes.size``); with ``--push-at JOINT`` (or
``JOINT:com``) a horizontal impulse of k N·s at that joint's origin (or its body's CoM), along
±x and ±y, given through the physics as the force p/dt over the first control period, so a
contact takes its share (the pushes of a robot standing on contacts). Reported: the largest k that
≥ 95 % of the learned seeds recover from. ``lqr_pendulum``, or ``--reference`` for any robot
(its model-based LQR, saturated at the torque bound), is the reference row: what the torque
bound allows a good linear controller.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from framework.config import compose_train_config
from framework.control.closed_loops import evaluation_env, member_controller
from framework.control.lqr import lqr_controller
from framework.control.rollout import Controller, closed_loop
from framework.dynamics import inverse_mass
from framework.env import PinocchioEnv
from framework.outputs import atomic_write
from framework.pushes import point_impulses
from framework.starts import equilibrium_state
from framework.tools.cli import CommandParser, UsageError, positive_int, run_command
from framework.trainer import build, train

PRESETS = ("paper_pendulum", "pendulum_robust", "pendulum_balance", "lqr_pendulum")
UNITS = {"velocity": "rad/s", "impulse": "N·m·s"}


def push_velocities(robot, size: float, unit: str) -> torch.Tensor:
    """Δv [2·nv, nv] of a push of ``size`` on each joint, + then −: ±k e_j, or M⁻¹(±k e_j)."""
    nv = robot.model.nv
    dv = torch.cat([torch.eye(nv, dtype=torch.float64), -torch.eye(nv, dtype=torch.float64)])
    if unit == "impulse":
        q, _ = equilibrium_state(robot)
        m_inv = inverse_mass(robot.model, robot.model.createData(), q.numpy())
        dv = dv @ torch.from_numpy(m_inv)  # M⁻¹ is symmetric
    return size * dv


def point_pushes(robot, at: str, size: float) -> torch.Tensor:
    """Generalized impulses Jᵀp [D, nv] of a horizontal push p = ±size N·s along x, then y, at
    ``at``: a joint's origin, or with ``:com`` the CoM of the body it carries, at the
    equilibrium; pushes that move nothing (y on a planar robot) are left out."""
    q, _ = equilibrium_state(robot)
    try:
        basis, _ = point_impulses(robot.model, q.numpy(), at)
    except ValueError as exc:
        raise UsageError(f"--push-at={at!r}; allowed: {exc}") from None
    return size * torch.from_numpy(np.stack([s * p for p in basis for s in (1.0, -1.0)]))


def recovers_pushed(env: PinocchioEnv, controller: Controller, impulses, steps: int,
                    members: int) -> torch.Tensor:  # fmt: skip
    """Bool [B]: member b, at rest at the equilibrium, given each generalized impulse
    ``impulses`` [D, nv] over the first period (the force p/dt), fails after none within
    ``steps`` (member-major rows, as :func:`recovers`)."""
    q, v = equilibrium_state(env.robot)
    e = evaluation_env(env, members * len(impulses))
    n = len(e.q_init)
    held = closed_loop(e, controller, q.expand(n, -1), v.expand(n, -1), steps, reinit=False,
                       record=False, push=(0, impulses.repeat(members, 1))).held  # fmt: skip
    return held.view(members, len(impulses)).all(1)


def recovers(env: PinocchioEnv, controller: Controller, dv, steps: int,
             members: int | None = None) -> torch.Tensor:  # fmt: skip
    """Bool [B]: member b, started at the equilibrium with each velocity change ``dv`` [D, nv]
    (a number: that kick on every joint), fails after none of them within ``steps``.

    The B·D robots (B = ``members``, default one per env row) run as one batch, member-major
    (row b·D + i: member b, push i); ``controller`` maps their observations [B·D, d] to torques.
    """
    b = env.batch_size[0] if members is None else members
    dv = torch.as_tensor(dv, dtype=torch.float64)
    dv = dv.expand(1, env.nv) if dv.dim() == 0 else dv
    q, v = equilibrium_state(env.robot)
    e = evaluation_env(env, b * len(dv))
    q0, v0 = q.expand(len(e.q_init), -1), (v + dv).repeat(b, 1)
    held = closed_loop(e, controller, q0, v0, steps, reinit=False, record=False).held
    return held.view(b, len(dv)).all(1)


def fractions(env, controller_for, sizes: np.ndarray, unit: str, steps: int,
              members: int, push_at: str | None = None) -> torch.Tensor:  # fmt: skip
    """[sizes, B]: which of the B ``members`` recover from every push of each size (Δv kicks,
    or with ``push_at`` the pushes of :func:`point_pushes` through the physics)."""
    if push_at is None and not env.robot.linearizable:
        raise UsageError(f"--push-at is needed for {env.robot.cfg.name}: a robot on contacts "
                         "is pushed through them (a joint, or JOINT:com)")  # fmt: skip
    rows = []
    for k in sizes:
        if push_at is not None:
            p = point_pushes(env.robot, push_at, float(k))
            rows.append(recovers_pushed(env, controller_for(len(p)), p, steps, members))
            continue
        dv = push_velocities(env.robot, float(k), unit)
        rows.append(recovers(env, controller_for(len(dv)), dv, steps, members))
    return torch.stack(rows)


def measure(preset: str, seeds: int, seed: int, kicks: np.ndarray, horizon: float,
            unit: str = "velocity", sim_time: float | None = None,
            push_at: str | None = None) -> dict:  # fmt: skip
    """Train ``preset`` over ``seeds`` seeds, then the recovery fraction of its learned seeds."""
    cfg = compose_train_config(
        [f"experiment={preset}", f"num_seeds={seeds}", f"seed={seed}", "log.progress=false",
         "log.members=0", "log.figures=false", "checkpoint_every=0", "eval.enabled=false",
         *([f"sim_time={sim_time}"] if sim_time is not None else [])]
    )  # fmt: skip
    r = train(cfg)
    learned = torch.tensor(r.success())
    steps = round(horizon / r.env.dt)
    controller_for = lambda _: member_controller(r.learner)  # noqa: E731
    ok = fractions(r.env, controller_for, kicks, unit, steps, cfg.num_seeds, push_at)
    fr = np.array([float(o[learned].double().mean()) if learned.any() else np.nan for o in ok])
    fr_all = ok.double().mean(1).numpy()
    return row(preset, int(learned.sum()), seeds, kicks, fr, fr_all)


def measure_run(run_dir: str, kicks: np.ndarray, horizon: float, unit: str = "velocity",
                push_at: str | None = None) -> tuple[dict, PinocchioEnv]:  # fmt: skip
    """The recovery fraction of a finished run's learned seeds (its summary.json's success),
    and the run's env (for its LQR row)."""
    from framework.tools.loaded_run import load_run

    path = Path(run_dir) / "summary.json"
    if not path.is_file():
        raise UsageError(f"--runs: {run_dir!r} has no summary.json; allowed: a finished run")
    summary = json.loads(path.read_text())
    r = load_run(run_dir)
    learned = torch.tensor(summary["success"], dtype=torch.bool)
    steps = round(horizon / r.env.dt)
    controller_for = lambda _: member_controller(r.learner)  # noqa: E731
    ok = fractions(r.env, controller_for, kicks, unit, steps, r.cfg.num_seeds, push_at)
    fr = np.array([float(o[learned].double().mean()) if learned.any() else np.nan for o in ok])
    label = summary.get("experiment") or r.robot.cfg.name
    name = f"{label} (seeds {r.cfg.seed}–{r.cfg.seed + r.cfg.num_seeds - 1})"
    return row(
        name, int(learned.sum()), r.cfg.num_seeds, kicks, fr, ok.double().mean(1).numpy()
    ), r.env


def reference(preset: str | PinocchioEnv, kicks: np.ndarray, horizon: float, unit: str,
              push_at: str | None = None) -> dict:  # fmt: skip
    """The row of the LQR (model-based, saturated at the torque bound) of ``preset``'s robot, or
    of an env's robot."""
    env = preset
    if isinstance(preset, str):
        env, _ = build(compose_train_config([f"experiment={preset}", "log.progress=false"]))
    law = lqr_controller(env.robot, env.dt)
    if law is None:
        name = env.robot.cfg.name
        allowed = "presets of a robot the LQR balances"
        raise UsageError(f"--reference: {name} has no stabilising LQR; allowed: {allowed}")
    ok = fractions(env, lambda d: law, kicks, unit, round(horizon / env.dt), 1, push_at)
    fr = ok.double().mean(1).numpy()
    return row(f"LQR of {env.robot.cfg.name} (model)", 1, 1, kicks, fr, fr)


def row(name: str, learned: int, seeds: int, kicks, fr, fr_all) -> dict:
    """One table row: the fractions and the largest push ≥ 95 % recover from."""
    return {
        "preset": name, "learned": learned, "seeds": seeds, "fractions": fr,
        "fractions_all": fr_all, "largest_kick": largest(kicks, fr),
        "largest_kick_all": largest(kicks, fr_all),
    }  # fmt: skip


def largest(kicks: np.ndarray, fractions: np.ndarray) -> float | None:
    """The largest k such that ≥ 95 % recover from every k' ≤ k (None: no seed to count)."""
    if np.isnan(fractions).all():
        return None
    bad = ~(fractions >= 0.95)
    first_fail = np.argmax(bad) if bad.any() else len(kicks)
    return float(kicks[first_fail - 1]) if first_fail > 0 else 0.0


def main(argv: list[str] | None = None) -> int:
    """Console entry point of ``pinrl-disturbance``: the table, and with ``--out`` its files."""
    return run_command("pinrl-disturbance", lambda: _main(argv))


def _main(argv: list[str] | None) -> int | None:
    p = CommandParser(prog="pinrl-disturbance", description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=positive_int, default=100)
    p.add_argument("--seed", type=int, default=0, help="first seed")
    p.add_argument("--max-kick", type=float, default=3.0, help="largest push tried (--unit)")
    p.add_argument("--step", type=float, default=0.05, help="push grid step (--unit)")
    p.add_argument(
        "--unit",
        choices=tuple(UNITS),
        default="velocity",
        help="velocity: kicks Δv in rad/s; impulse: p in N·m·s, Δv = M⁻¹p",
    )
    p.add_argument(
        "--reference",
        action="store_true",
        help="add the row of the first preset's robot's LQR (model-based)",
    )
    p.add_argument(
        "--push-at",
        help="with --unit impulse: push horizontally (N·s) at this "
        "joint's origin, or JOINT:com its body's CoM, through the physics",
    )
    p.add_argument("--horizon", type=float, default=5.0, help="s to survive after the kick")
    p.add_argument("--sim-time", type=float, help="override every preset's sim_time (s)")
    p.add_argument("--presets", default=",".join(PRESETS))
    p.add_argument("--runs", help="finished run directories (a,b,…) to push instead of training "
                   "--presets; --reference then uses the first run's experiment")  # fmt: skip
    p.add_argument("--out", help="folder for disturbance.md and disturbance.png")
    a = p.parse_args(argv)
    if a.push_at is not None and a.unit != "impulse":
        raise UsageError(f"--push-at={a.push_at!r} pushes an impulse; allowed: with --unit impulse")
    kicks = np.round(np.arange(0.0, a.max_kick + 1e-9, a.step), 6)
    if a.runs:
        runs = a.runs.split(",")
        measured = [measure_run(d, kicks, a.horizon, a.unit, a.push_at) for d in runs]
        rows, first = [m[0] for m in measured], measured[0][1]
    else:
        presets = a.presets.split(",")
        rows = [measure(pr, a.seeds, a.seed, kicks, a.horizon, a.unit, a.sim_time, a.push_at)
                for pr in presets]  # fmt: skip
        first = presets[0]
    if a.reference:
        rows.append(reference(first, kicks, a.horizon, a.unit, a.push_at))
    what = "kick Δv" if a.unit == "velocity" else "push p on one joint"
    unit = UNITS[a.unit]
    if a.push_at is not None:
        what, unit = f"push p at {a.push_at} (±x, ±y)", "N·s"
    flags = f" --unit {a.unit}" * (a.unit != "velocity") + " --reference" * a.reference
    flags += f" --push-at {a.push_at}" * (a.push_at is not None)
    if a.sim_time is not None:
        flags += f" --sim-time {a.sim_time:g}"
    what_ran = (
        f"--runs {a.runs}" if a.runs else f"--seeds {a.seeds} --seed {a.seed} --presets {a.presets}"
    )
    lines = [
        f"`pinrl-disturbance {what_ran} --max-kick {a.max_kick:g} --step {a.step:g} "
        f"--horizon {a.horizon:g}{flags}`",
        "",
        f"| preset | learned seeds | largest {what} that ≥ 95 % of learned seeds recover from "
        f"({unit}) | … of all seeds |",
        "| --- | ---: | ---: | ---: |",
    ]
    for r in rows:
        learned = "–" if r["largest_kick"] is None else f"{r['largest_kick']:g}"
        lines.append(f"| {r['preset']} | {r['learned']}/{r['seeds']} | {learned} | "
                     f"{r['largest_kick_all']:g} |")  # fmt: skip
    print("\n".join(lines))
    if not a.out:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "disturbance.md", lambda t: t.write_text("\n".join(lines) + "\n"))
    csv = ["kick," + ",".join(f"{r['preset']},{r['preset']}_all" for r in rows)]
    csv += [
        f"{k:g}," + ",".join(f"{r['fractions'][i]:.4g},{r['fractions_all'][i]:.4g}" for r in rows)
        for i, k in enumerate(kicks)
    ]
    atomic_write(out / "disturbance.csv", lambda t: t.write_text("\n".join(csv) + "\n"))
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for r in rows:
        if r["learned"]:
            ax.plot(kicks, r["fractions"], "o-", ms=3,
                    label=f"{r['preset']} ({r['learned']} learned)")  # fmt: skip
        else:
            ax.plot(kicks, r["fractions_all"], "s--", ms=3, label=f"{r['preset']} (all seeds)")
    ax.axhline(0.95, color="grey", ls=":", label="95 %")
    ax.set_xlabel(f"{what} from upright ({unit}), both signs")
    ax.set_ylabel("fraction of seeds recovering")
    ax.set_title(f"deterministic learned policies, {a.horizon:g} s after the kick", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_write(out / "disturbance.png", lambda t: fig.savefig(t, dpi=110, format="png"))

"""``pinrl-presets``: every pendulum preset trained over the same seeds, its basin beside the LQR
(balance tasks) or the energy reference (swing-ups: ``basin_vs_ref`` is ``basin_vs_reference``).

For each preset: ``num_seeds`` seeds as one batch, the paper's success (no failure in the
last half of the run, from the preset's own starts), then the evaluation of every run
(:mod:`framework.control.evaluation`: each seed's deterministic policy from the 121 starts of
the pendulum's box, and ±k kicks from upright). ``--at`` evaluates the same runs at earlier
simulated times too, from their checkpoints. Writes ``presets.md`` (dated, with the command),
``presets.json`` and ``presets.png`` (the spread of basin_vs_ref per preset) into ``--out``,
and ``learners.md``: the learner × robot table (success, median basin_vs_ref, env-steps to
success, wall as a ratio to the paper's learner, ``paper_pendulum``, run in the same call on the
same seeds; it is added first if ``--presets`` lacks it).
"""

from __future__ import annotations

import datetime
import json
import sys
from pathlib import Path

import numpy as np
import torch

from framework.config import compose_train_config
from framework.control.evaluation import evaluate
from framework.outputs import atomic_write
from framework.tools.cli import CommandParser, positive_int, run_command
from framework.trainer import build, train

PRESETS = (
    "paper_pendulum",
    "pendulum_robust",
    "pendulum_balance",
    "pendulum_mlp",
    "pendulum_ppo",
    "lqr_pendulum",
)
BASELINE = "paper_pendulum"
"""The paper's learner on the paper's task: the wall-time unit of the learner table."""
ROBOT_ORDER = {"pendulum": 0, "cartpole": 1, "acrobot": 2, "leg_swing": 3, "leg_balance": 4}
TARGET = 0.8
"""The basin bar: a seed holds at least this fraction of the LQR-held starts."""


def row(preset: str, seeds: int, seed: int, kick: float, at: list[float],
        sim_time: float | None) -> dict:  # fmt: skip
    """Train ``preset`` over ``seeds`` seeds; its success, basin and kicks at each time in ``at``
    and at the end."""
    overrides = [f"experiment={preset}", f"num_seeds={seeds}", f"seed={seed}",
                 "log.progress=false", "log.members=0", "log.figures=false",
                 f"eval.kicks=[{kick}]"]  # fmt: skip
    if sim_time is not None:
        overrides.append(f"sim_time={sim_time}")
    cfg = compose_train_config(overrides)
    times = sorted(t for t in at if t < cfg.sim_time)
    steps = [round(t / cfg.env.dt) for t in times]
    earlier = {}
    if steps:
        cfg.checkpoint_every = int(np.gcd.reduce(steps))
    probe_env, probe = build(cfg)

    def on_checkpoint(ckpt: dict) -> None:
        if ckpt["step"] in steps:
            probe.load_state_dict(ckpt["learner"])
            earlier[ckpt["step"] * cfg.env.dt] = evaluate(probe_env, probe, cfg.eval).summary()

    result = train(cfg, on_checkpoint=on_checkpoint if steps else None)
    final = evaluate(result.env, result.learner, cfg.eval).summary()
    learned = torch.tensor(result.success())
    out = {"preset": preset, "sim_time": cfg.sim_time, "seeds": seeds, "seed": seed,
           "robot": cfg.robot.name, "learner": cfg.learner.name, "num_envs": cfg.num_envs,
           "uses_model": uses_model(cfg), "success_rate": float(learned.double().mean()),
           "env_steps_to_success": steps_to_success(result), "wall_s": result.wall_time,
           "at": {}}  # fmt: skip
    for t, s in [*sorted(earlier.items()), (cfg.sim_time, final)]:
        ref = s["eval_reference"]
        vs = np.array(s[f"basin_vs_{ref}"], dtype=float)
        kick = np.array([k[0] for k in s.get("kick_recovered", [])], dtype=bool)
        kick_learned = float(kick[learned.numpy()].mean()) if learned.any() and len(kick) else None
        out["at"][f"{t:g}"] = {
            "reference": ref,
            "basin_median": s["basin_median"],
            "basin_vs_ref": vs.tolist(),
            "basin_vs_ref_median": float(np.median(vs)),
            "basin_vs_ref_q10": float(np.quantile(vs, 0.1)),
            "reach_target": float((vs >= TARGET).mean()),
            "kick_recovered_learned": kick_learned,
            "kick_recovered_all": float(kick.mean()) if len(kick) else None,
            "basin_ref": s[f"basin_{ref}"],
            "time_to_goal_median": s.get("time_to_goal_median"),
            "time_to_goal_reference": s.get("time_to_goal_reference"),
        }
    return out


def uses_model(cfg) -> bool:
    """True if the learner has the robot's model inside (the LQR, or a residual on it)."""
    return cfg.learner.name == "lqr" or getattr(cfg.learner, "action_offset", "none") == "lqr"


def steps_to_success(result) -> float | None:
    """Median over the successful members of the env-steps (transitions of all its K robots)
    up to its last failure, 0 if it never failed; None if no member succeeded."""
    k = result.cfg.num_envs
    done = [(s[-1] + 1) * k if s else 0 for s, ok in zip(result.failure_steps, result.success())
            if ok]  # fmt: skip
    return float(np.median(done)) if done else None


def learner_table(rows: list[dict]) -> list[str]:
    """Learner × robot: success, median basin_vs_ref, env-steps to success, wall ratio."""
    paper = next(r for r in rows if r["preset"] == BASELINE)
    lines = [
        "| robot | preset | learner | K robots per seed | model inside | simulated s | success "
        "| median basin_vs_ref (ref) | env-steps to success (median) | wall / paper learner's |",
        "| --- | --- | --- | ---: | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in sorted(rows, key=lambda r: ROBOT_ORDER.get(r["robot"], len(ROBOT_ORDER))):
        final = r["at"][f"{r['sim_time']:g}"]
        n = r["env_steps_to_success"]
        lines.append(
            f"| {r['robot']} | `{r['preset']}` | {r['learner']} | {r['num_envs']} | "
            f"{'yes (LQR)' if r['uses_model'] else 'no'} | {r['sim_time']:g} | "
            f"{r['success_rate']:.2f} | {final['basin_vs_ref_median']:.2f} "
            f"({final['reference']}) | "
            f"{'–' if n is None else f'{n:,.0f}'} | {r['wall_s'] / paper['wall_s']:.2f} |"
        )
    return lines


def table(rows: list[dict], kick: float) -> list[str]:
    """The markdown table of ``rows``."""
    lines = [
        f"| preset | simulated s | success (paper's rule) | median basin | median basin_vs_ref "
        f"(q10) | seeds with basin_vs_ref ≥ {TARGET} | recovering from ±{kick:g} rad/s: all "
        "seeds (learned seeds) | median time to upright, reference's (s) | loop wall (s) |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        for t, a in r["at"].items():
            learned, every = a["kick_recovered_learned"], a.get("kick_recovered_all")
            kick_cell = (
                "–"
                if every is None
                else (f"{every:.2f} ({'–' if learned is None else f'{learned:.2f}'})")
            )
            goal, ref_goal = a.get("time_to_goal_median"), a.get("time_to_goal_reference")
            goal_cell = (
                "–"
                if ref_goal is None
                else (f"{'–' if goal is None else f'{goal:.2f}'}, {ref_goal:.2f}")
            )
            final = float(t) == r["sim_time"]
            lines.append(
                f"| {r['preset']} | {t} | {r['success_rate']:.2f}{'' if final else ' (at end)'} | "
                f"{a['basin_median']:.2f} | {a['basin_vs_ref_median']:.2f} "
                f"({a['basin_vs_ref_q10']:.2f}) {a['reference']} | {a['reach_target']:.2f} | "
                f"{kick_cell} | {goal_cell} | {r['wall_s']:.0f} |"
            )
    return lines


def figure(rows: list[dict], path: Path) -> None:
    """Box plots of each preset's basin_vs_ref over its seeds, at the end of its run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.6))
    data = [r["at"][f"{r['sim_time']:g}"]["basin_vs_ref"] for r in rows]
    ax.boxplot(data, whis=(10, 90))
    ax.set_xticks(range(1, len(rows) + 1), [r["preset"] for r in rows], fontsize=8)
    ax.axhline(TARGET, color="grey", ls=":", label=f"target {TARGET}")
    ax.set_ylabel("basin_vs_ref per seed")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    ax.set_title("fraction of the reference-held starts (LQR, or the energy swing-up) each "
                 "seed's learned policy holds", fontsize=9)  # fmt: skip
    fig.tight_layout()
    atomic_write(path, lambda t: fig.savefig(t, dpi=110, format="png"))
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Console entry point of ``pinrl-presets``."""
    return run_command("pinrl-presets", lambda: _main(argv))


def _main(argv: list[str] | None) -> int | None:
    p = CommandParser(prog="pinrl-presets", description=__doc__.splitlines()[0])
    p.add_argument("--presets", default=",".join(PRESETS))
    p.add_argument("--seeds", type=positive_int, default=100)
    p.add_argument("--seed", type=int, default=0, help="first seed")
    p.add_argument("--kick", type=float, default=1.0, help="kick from upright, rad/s")
    p.add_argument("--at", default="", help="also evaluate at these simulated times, s (a,b,…)")
    p.add_argument("--sim-time", type=float, help="override every preset's sim_time")
    p.add_argument("--out", type=Path, help="folder for presets.md, .json, .png")
    a = p.parse_args(argv)
    at = [float(t) for t in a.at.split(",") if t]
    presets = a.presets.split(",")
    if BASELINE not in presets:
        presets.insert(0, BASELINE)
    rows = [row(pr, a.seeds, a.seed, a.kick, at, a.sim_time) for pr in presets]
    cmd = "pinrl-presets " + " ".join(argv if argv is not None else sys.argv[1:])
    seeds = f"seeds {a.seed}–{a.seed + a.seeds - 1}"
    head = f"Measured {datetime.date.today()} with `{cmd}`, {seeds}, on this machine."
    lines = [head, "", *table(rows, a.kick)]
    learners = [head, "", *learner_table(rows)]
    print("\n".join(lines + [""] + learners[2:]))
    if a.out:
        a.out.mkdir(parents=True, exist_ok=True)
        figure(rows, a.out / "presets.png")
        atomic_write(a.out / "presets.json", lambda t: t.write_text(json.dumps(rows, indent=1)))
        atomic_write(a.out / "presets.md", lambda t: t.write_text("\n".join(lines) + "\n"))
        atomic_write(a.out / "learners.md", lambda t: t.write_text("\n".join(learners) + "\n"))
    return 0


if __name__ == "__main__":
    sys.exit(main())

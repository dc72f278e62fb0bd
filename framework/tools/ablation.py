"""``pinrl-ablation``: each improvement of ``experiment=pendulum_robust`` switched off alone.

Every row runs the robust preset over ``--seeds`` seeds in one batch with one change
back to the paper's value; the table (success rate, median failures, final V̂ within 5 %
of V_max on the successful seeds) goes to stdout and, with ``--out``, to a markdown file.
"""

from __future__ import annotations

import statistics
from pathlib import Path

from framework.config import compose_train_config
from framework.outputs import atomic_write
from framework.tools.cli import CommandParser, positive_int, run_command
from framework.trainer import train

ROWS = [
    ("pendulum_robust (all improvements)", []),
    ("actor_trace=0 (no actor eligibility trace)", ["learner.actor_trace=0"]),
    ("critic_lr_normalized=false (plain η = 0.5)", ["learner.critic_lr_normalized=false"]),
    ("gamma=0.8 (the paper's discount)", ["learner.gamma=0.8"]),
    ("sigma0=0.53 (the paper's noise)", ["learner.sigma0=0.53"]),
    ("actor_lr=0.9 (the paper's actor rate)", ["learner.actor_lr=0.9"]),
]


def measure(overrides: list[str], seeds: int, seed: int, sim_time: float = 120.0) -> dict:
    """Outcome of the robust preset with ``overrides`` over ``seeds`` seeds."""
    cfg = compose_train_config(
        ["experiment=pendulum_robust", f"num_seeds={seeds}", f"seed={seed}", f"sim_time={sim_time}",
         "log.progress=false", "log.members=0", "log.figures=false", *overrides]
    )  # fmt: skip
    r = train(cfg)
    ok = r.success()
    v_max = r.learner.v_max
    near = sum(
        1 for s, v in zip(ok, r.final_value.tolist()) if s and abs(v - v_max) <= 0.05 * v_max
    )
    return {
        "success_rate": sum(ok) / seeds,
        "failures_median": statistics.median(r.failures.tolist()),
        "near": near,
        "successful": sum(ok),
    }


def main(argv: list[str] | None = None) -> int:
    """Console entry point of ``pinrl-ablation``."""
    return run_command("pinrl-ablation", lambda: _main(argv))


def _main(argv: list[str] | None) -> int | None:
    p = CommandParser(prog="pinrl-ablation", description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=positive_int, default=100)
    p.add_argument("--seed", type=int, default=0, help="first seed")
    p.add_argument("--sim-time", type=float, default=120.0, help="s per run (the preset's 120)")
    p.add_argument("--out", help="also write the markdown table here")
    a = p.parse_args(argv)
    lines = [
        f"`pinrl-ablation --seeds {a.seeds} --seed {a.seed}`",
        "",
        "| configuration | success rate | median failures | final V̂ within 5 % of V_max |",
        "| --- | ---: | ---: | ---: |",
    ]
    for name, overrides in ROWS:
        m = measure(overrides, a.seeds, a.seed, a.sim_time)
        lines.append(
            f"| {name} | {m['success_rate']:.2f} | {m['failures_median']:g} | "
            f"{m['near']}/{m['successful']} |"
        )
        print(lines[-1], flush=True)
    if a.out:
        atomic_write(Path(a.out), lambda tmp: tmp.write_text("\n".join(lines) + "\n"))

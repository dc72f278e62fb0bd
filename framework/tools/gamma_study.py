"""``pinrl-gamma-study``: the paper's γ claim measured — outcome and conditioning against γ.

For each γ the paper's experiment runs over ``--seeds`` seeds in one batch, recording the
second moments of the visited (φ(x), φ(x')). Written to ``--out``: ``gamma_study.csv``,
``gamma_study.md`` (the table) and ``gamma_study.png``.
"""

from __future__ import annotations

import statistics
import warnings
from pathlib import Path

from framework.config import compose_train_config
from framework.outputs import atomic_write
from framework.tools.cli import CommandParser, positive_int, run_command
from framework.trainer import train

COLUMNS = [
    "gamma", "seeds", "success_rate", "failures_median", "failures_q10", "failures_q90",
    "final_value_median", "v_max", "relative_condition", "visited_condition", "wall_s",
]  # fmt: skip


def study(gammas: list[float], seeds: int, seed: int, sim_time: float, extra: list[str]) -> list:
    """One row per γ (see COLUMNS)."""
    rows = []
    for g in gammas:
        cfg = compose_train_config(
            [f"learner.gamma={g}", f"num_seeds={seeds}", f"seed={seed}", f"sim_time={sim_time}",
             "log.progress=false", "log.members=0", "log.td_gram_every=5", *extra]
        )  # fmt: skip
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # η = 0.6 is above 2/(1+γ)² for γ > 0.826
            r = train(cfg)
        failures = sorted(r.failures.tolist())
        q = statistics.quantiles(failures, n=10, method="inclusive") if seeds > 1 else failures * 9
        rows.append(
            {
                "gamma": g,
                "seeds": seeds,
                "success_rate": sum(r.success()) / seeds,
                "failures_median": statistics.median(failures),
                "failures_q10": q[0],
                "failures_q90": q[-1],
                "final_value_median": statistics.median(r.final_value.tolist()),
                "v_max": r.learner.v_max,
                "relative_condition": r.td_moments.relative_condition(g),
                "visited_condition": r.td_moments.visited_condition(g),
                "wall_s": r.wall_time,
            }
        )
        print(", ".join(f"{k}={v:.4g}" for k, v in rows[-1].items()), flush=True)
    return rows


def write(rows: list[dict], out: Path, command: str) -> None:
    """gamma_study.csv, .md and .png in ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    csv = (
        ",".join(COLUMNS)
        + "\n"
        + "".join(",".join(f"{r[c]:.6g}" for c in COLUMNS) + "\n" for r in rows)
    )
    atomic_write(out / "gamma_study.csv", lambda p: p.write_text(csv))
    md = [
        f"`{command}`",
        "",
        "| γ | success rate | failures median (10–90 %) | final V̂ median / V_max | "
        "relative cond. E[ψψᵀ] | cond. on visited basis |",
        "| ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        md.append(
            f"| {r['gamma']:g} | {r['success_rate']:.2f} | {r['failures_median']:g} "
            f"({r['failures_q10']:g}–{r['failures_q90']:g}) | {r['final_value_median']:.2f} / "
            f"{r['v_max']:.1f} | {r['relative_condition']:.3g} | {r['visited_condition']:.3g} |"
        )
    atomic_write(out / "gamma_study.md", lambda p: p.write_text("\n".join(md) + "\n"))

    g = [r["gamma"] for r in rows]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    ax1.plot(g, [r["success_rate"] for r in rows], "o-", label="success rate")
    ax1.set_ylabel("success rate")
    ax1b = ax1.twinx()
    ax1b.plot(g, [r["failures_median"] for r in rows], "s--", color="tab:red")
    ax1b.fill_between(
        g, [r["failures_q10"] for r in rows], [r["failures_q90"] for r in rows],
        color="tab:red", alpha=0.15,
    )  # fmt: skip
    ax1b.set_ylabel("failures per seed (median, 10–90 %)", color="tab:red")
    ax1.set_title(f"paper's pendulum, {rows[0]['seeds']} seeds per γ", fontsize=10)
    ax2.semilogy(g, [r["relative_condition"] for r in rows], "o-", label="relative to E[φφᵀ]")
    ax2.semilogy(g, [r["visited_condition"] for r in rows], "s--", label="on visited basis")
    ax2.semilogy(g, [1 / (1 - x) ** 2 for x in g], ":", color="grey", label="1/(1−γ)²")
    ax2.set_ylabel("condition number of E[ψψᵀ]")
    ax2.set_xlabel("discount factor γ")
    ax2.legend(fontsize=8)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    atomic_write(out / "gamma_study.png", lambda p: fig.savefig(p, dpi=110, format="png"))


def main(argv: list[str] | None = None) -> int:
    """Console entry point of ``pinrl-gamma-study``."""
    return run_command("pinrl-gamma-study", lambda: _main(argv))


def _main(argv: list[str] | None) -> int | None:
    p = CommandParser(prog="pinrl-gamma-study", description=__doc__.splitlines()[0])
    p.add_argument("--gammas", default="0.6,0.7,0.8,0.85,0.9,0.95")
    p.add_argument("--seeds", type=positive_int, default=100)
    p.add_argument("--seed", type=int, default=0, help="first seed")
    p.add_argument("--sim-time", type=float, default=120.0)
    p.add_argument("--out", default="docs/gamma_study")
    p.add_argument(
        "overrides", nargs="*", help="extra config overrides, e.g. learner.critic_lr=0.5"
    )
    a = p.parse_args(argv)
    rows = study([float(x) for x in a.gammas.split(",")], a.seeds, a.seed, a.sim_time, a.overrides)
    command = "pinrl-gamma-study " + " ".join(
        argv if argv is not None else __import__("sys").argv[1:]
    )
    write(rows, Path(a.out), command.strip())

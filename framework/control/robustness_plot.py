"""robustness.png and robustness.md: the basin on mismatched plants against the size of the
mismatch, the learned controllers (median and 10–90 % of the members) beside the nominal
model's reference."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from framework.atomic import atomic_write  # noqa: E402


def describe(perturb: dict) -> str:
    """A short line of the ranges (``eval_perturb`` of summary.json)."""
    parts = []
    for name, value in perturb.items():
        if name in ("plants", "seed"):
            continue
        if isinstance(value, list):
            parts.append(f"{name} [{value[0]:.3g}, {value[1]:.3g}]")
        elif name != "links":
            parts.append(f"{name} {value:g}")
    return ", ".join(parts)


def robustness_figure(rows: list[dict], out: Path) -> None:
    """Write ``out``: basin_perturbed (members) and the reference's against the scale of the
    ranges; each row is one scale's summary fields and ``perturb_scale``."""
    rows = sorted(rows, key=lambda r: r["perturb_scale"])
    x = np.array([r["perturb_scale"] for r in rows])
    ref = "reference" if "basin_perturbed_reference" in rows[0] else "lqr"
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    med = [r["basin_perturbed_median"] for r in rows]
    ax.fill_between(x, [r["basin_perturbed_q10"] for r in rows],
                    [r["basin_perturbed_q90"] for r in rows], color="tab:blue", alpha=0.2,
                    label="learned, 10–90 % of members")  # fmt: skip
    ax.plot(x, med, "o-", color="tab:blue", label="learned, median member")
    base = [r.get(f"basin_perturbed_{ref}") for r in rows]
    if all(b is not None for b in base):
        ax.plot(x, base, "s--", color="black", label=f"{ref.upper()} of the nominal model")
    widest = describe(rows[-1]["eval_perturb"])
    ax.set_xlabel(f"scale of the ranges ({x[-1]:g}: {widest})", fontsize=8)
    ax.set_ylabel("fraction of the box's starts held")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"basin on {rows[0]['eval_perturb']['plants']} perturbed plants per scale")
    fig.tight_layout()
    atomic_write(out, lambda p: fig.savefig(p, format="png", dpi=110))
    plt.close(fig)


def robustness_table(rows: list[dict], command: str) -> str:
    """robustness.md: one row per scale (its ranges, the members' basin_perturbed median and
    10–90 %, the reference's, the median ratio), under the command that measured it."""
    rows = sorted(rows, key=lambda r: r["perturb_scale"])
    ref = "reference" if "basin_perturbed_reference" in rows[0] else "lqr"
    plants = rows[0]["eval_perturb"]["plants"]
    lines = [f"Measured by `{command}`: each member and the {ref.upper()} of the nominal model "
             f"on the same {plants} test plants per row, from the same starts.", "",
             f"| scale | ranges | learned basin, median (10–90 %) | {ref.upper()} basin "
             f"| learned / {ref.upper()}, median |",
             "| ---: | --- | ---: | ---: | ---: |"]  # fmt: skip
    for r in rows:
        base = r.get(f"basin_perturbed_{ref}")
        vs = r.get(f"basin_perturbed_vs_{ref}_median")
        lines.append(
            f"| {r['perturb_scale']:g} | {describe(r['eval_perturb']) or 'the model'} "
            f"| {r['basin_perturbed_median']:.3f} ({r['basin_perturbed_q10']:.3f}–"
            f"{r['basin_perturbed_q90']:.3f}) | {'–' if base is None else f'{base:.3f}'} "
            f"| {'–' if vs is None else f'{vs:.2f}×'} |"
        )
    return "\n".join(lines) + "\n"

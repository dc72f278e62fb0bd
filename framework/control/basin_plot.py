"""figures/basin.png: which test starts a learned controller holds, beside the LQR.

A 1-joint robot gets a map over (q, v) of the held and failed starts, one panel for the
member, one for the LQR. A robot with more joints gets, per direction of the start offset
(the state entry whose offset is largest relative to the box, and its sign), the fraction
of starts held by the member, by the median member and by the LQR.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from framework.atomic import atomic_write  # noqa: E402

if TYPE_CHECKING:
    from framework.control.basin import Basin


REFERENCE_TITLES = {"lqr": "LQR (Q = I, R = I)", "reference": "energy swing-up + LQR catch"}
"""Panel titles of the reference controllers (Basin.reference)."""


def _map(ax, basin: Basin, held: np.ndarray, title: str, names: list[str],
         outline: np.ndarray | None = None, seen: np.ndarray | None = None) -> None:  # fmt: skip
    off = basin.starts.offset.numpy()
    box = basin.starts.in_box.numpy()
    if seen is not None:  # a member tested from its own sample: only its starts
        box, outline = box & seen, None
    for mask, color, label in ((held, "tab:green", "held"), (~held, "tab:red", "failed")):
        sel = mask & box
        ax.scatter(off[sel, 0], off[sel, 1], s=14, c=color, marker="s", label=label)
        kick = mask & ~box
        if kick.any():
            ax.scatter(off[kick, 0], off[kick, 1], s=40, c=color, marker="D", edgecolors="k")
    if outline is not None and box.sum() >= 3 and 0 < outline[box].mean() < 1:
        ax.tricontour(off[box, 0], off[box, 1], outline[box].astype(float), levels=[0.5],
                      colors="k", linewidths=1.2)  # fmt: skip
        ax.plot([], [], "k-", lw=1.2, label="reference's outline")
    frac = held[box].mean()
    ax.set_title(f"{title}: {frac:.0%} of {box.sum()} starts held", fontsize=9)
    ax.set_xlabel(f"δ{names[0]} at start")
    ax.set_ylabel(f"δ{names[1]} at start")
    ax.grid(alpha=0.3)


def directions(basin: Basin) -> np.ndarray:
    """Direction index [S] in 0 … 2n−1 of each start: 2j (+) or 2j + 1 (−) for the state entry
    j whose offset from the box's centre is largest relative to the box's half-width."""
    lo, hi = basin.starts.box_low.numpy(), basin.starts.box_high.numpy()
    half = np.where(hi - lo > 0, (hi - lo) / 2, 1.0)
    rel = (basin.starts.offset.numpy() - (hi + lo) / 2) / half
    j = np.abs(rel).argmax(-1)
    sign = rel[np.arange(len(rel)), j] < 0
    return 2 * j + sign


def basin_figure(basin: Basin, names: list[str], path: Path, member: int = 0) -> Path:
    """Write the basin figure of ``member`` to ``path`` (``names``: the state entries)."""
    held = basin.held[member].numpy()
    lqr = None if basin.held_lqr is None else basin.held_lqr.numpy()
    tested = None if basin.tested is None else basin.tested.numpy()
    seen = None if tested is None else tested[member]
    path.parent.mkdir(parents=True, exist_ok=True)
    if len(names) == 2:
        fig, axes = plt.subplots(1, 2 if lqr is not None else 1, figsize=(9, 3.8), squeeze=False)
        _map(axes[0, 0], basin, held, f"member {member}", names, lqr, seen)
        if lqr is not None:
            _map(axes[0, 1], basin, lqr, REFERENCE_TITLES[basin.reference], names)
        axes[0, 0].legend(fontsize=8, loc="upper right")
    else:
        box = basin.starts.in_box.numpy()
        d = directions(basin)[box]
        labels = [f"{s}{n}" for n in names for s in ("+", "−")]
        every = basin.held.numpy().astype(float)
        if tested is not None:  # each member's own sample: NaN where it was not tested
            every[~tested] = np.nan
        median = np.nanmedian(every[:, box], axis=0) if len(basin.held) > 1 else None
        ref = REFERENCE_TITLES[basin.reference]
        rows = [(every[member, box], f"member {member}"),
                (lqr[box] if lqr is not None else None, ref)]  # fmt: skip
        if median is not None:
            rows.insert(1, (median, "median member"))
        fig, ax = plt.subplots(figsize=(max(7, 0.6 * len(labels)), 3.8))
        width = 0.8 / len(rows)
        for i, (h, label) in enumerate(rows):
            if h is None:
                continue
            h = np.asarray(h, dtype=float)
            frac = [np.nanmean(h[d == k]) if np.isfinite(h[d == k]).any() else np.nan
                    for k in range(len(labels))]  # fmt: skip
            ax.bar(np.arange(len(labels)) + (i - (len(rows) - 1) / 2) * width, frac, width,
                   label=f"{label}: {np.nanmean(h):.0%}")  # fmt: skip
        ax.set_xticks(np.arange(len(labels)), labels, rotation=45, fontsize=8)
        ax.set_ylabel("fraction of starts held")
        ax.set_xlabel("largest start offset (relative to the box) and its sign")
        ax.set_ylim(0, 1.05)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3, axis="y")
    rule = (f"held for {basin.seconds:g} s" if basin.goal_seconds is None else
            f"in the goal region from {basin.goal_seconds:g} s to {basin.seconds:g} s")  # fmt: skip
    fig.suptitle(f"{rule}, deterministic policy", fontsize=9)
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
    return path

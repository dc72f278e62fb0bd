"""Sweep summary of a Hydra multirun: ``sweep_summary.csv`` and ``sweep_summary.png``.

A Hydra callback (``hydra.callbacks.sweep_summary`` in conf/config.yaml). At the end of a
multirun it reads every job directory of the sweep from disk (``summary.json`` and
``.hydra/overrides.yaml``), so it works whatever process or machine ran the jobs (basic,
joblib, submitit). A job directory without a readable summary.json counts as failed.
``python -m framework.tools.sweep <sweep dir>`` writes the same files for an existing sweep.

Member i of a job is seed + i: two jobs whose configs differ only in seed or num_seeds and
whose member seeds intersect ran the same members twice. Such a sweep gets no summary (it
would pool them as independent); pinrl-train refuses to launch one (framework/tools/train.py).
"""

from __future__ import annotations

import csv
import json
import math
import statistics
import sys
from collections.abc import Hashable, Iterable, Sequence
from pathlib import Path
from typing import Any

from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

CSV_NAME = "sweep_summary.csv"
PNG_NAME = "sweep_summary.png"
METRIC_COLUMNS = [
    "status", "success_rate", "failures_median", "final_value_median", "num_seeds", "wall_time",
    "run_dir",
]  # fmt: skip

MEMBER_KEYS = ("seed", "num_seeds")
"""The overrides that choose a job's members: seed, seed + 1, …, seed + num_seeds − 1."""
PROG = "python -m framework.tools.sweep"

_pending: Path | None = None  # sweep dir of a multirun that started here and has no summary yet


def _parse_overrides(lines: list[str]) -> dict[str, str]:
    """``{key: value}`` of a job's override lines (``~key`` gives ``~``)."""
    try:
        parsed = OverridesParser.create().parse_overrides(lines)
    except HydraException:
        return dict(line.lstrip("+~").partition("=")[::2] for line in lines)
    out = {}
    for o in parsed:
        key = o.key_or_group + (f"@{o.package}" if o.package else "")
        out[key] = "~" if o.is_delete() else o.get_value_element_as_str()
    return out


def _job_num(job_dir: Path) -> int | None:
    """Hydra's job number of a job directory (from .hydra/hydra.yaml, else the dir name)."""
    hydra_yaml = job_dir / ".hydra" / "hydra.yaml"
    if hydra_yaml.exists():
        num = OmegaConf.select(OmegaConf.load(hydra_yaml), "hydra.job.num", default=None)
        if isinstance(num, int):
            return num
    return int(job_dir.name) if job_dir.name.isdigit() else None


def _job_dirs(sweep_dir: Path) -> list[tuple[int | None, Path]]:
    """(job number, dir) of each sub-directory holding ``.hydra/`` or named by a number."""
    jobs = []
    for d in sweep_dir.iterdir():
        if d.is_dir() and not d.name.startswith("."):
            if (d / ".hydra").is_dir() or d.name.isdigit():
                jobs.append((_job_num(d), d))
    return sorted(jobs, key=lambda j: (j[0] is None, j[0] or 0, j[1].name))


def _read_summary(job_dir: Path) -> dict | None:
    """The job's summary.json, or None if it is missing or unreadable (a failed job)."""
    try:
        return json.loads((job_dir / "summary.json").read_text())
    except (OSError, ValueError):
        return None


class MemberOverlapError(ValueError):
    """Two jobs of a sweep, equal besides seed and num_seeds, ran some of the same members."""


def overlapping_members(
    jobs: Sequence[tuple[Hashable, Iterable[int]]],
) -> list[tuple[int, int, list[int]]]:
    """``(i, j, shared seeds)`` for each pair of jobs i < j with the same config key (the job's
    config without seed and num_seeds) whose member seeds intersect."""
    groups: dict[Hashable, list[tuple[int, set[int]]]] = {}
    pairs = []
    for j, (key, seeds) in enumerate(jobs):
        mine = set(seeds)
        for i, theirs in groups.setdefault(key, []):
            if shared := mine & theirs:
                pairs.append((i, j, sorted(shared)))
        groups[key].append((j, mine))
    return sorted(pairs)


def seed_ranges(seeds: Iterable[int]) -> str:
    """Seeds as ``0…19`` or ``1, 4…6``: runs of consecutive seeds written first…last."""
    runs: list[list[int]] = []
    for s in sorted(set(seeds)):
        if runs and s == runs[-1][1] + 1:
            runs[-1][1] = s
        else:
            runs.append([s, s])
    return ", ".join(str(a) if a == b else f"{a}…{b}" for a, b in runs)


def _member_seeds(summary: dict) -> list[int]:
    """A job's member seeds: summary.json's ``seeds`` (seed … seed + num_seeds − 1 if absent)."""
    if "seeds" in summary:
        return [int(s) for s in summary["seeds"]]
    return list(range(summary.get("seed", 0), summary.get("seed", 0) + summary["num_seeds"]))


def _refuse_overlaps(jobs: list[tuple[Any, tuple, list[int]]]) -> None:
    """Raise MemberOverlapError for the first pair of (job, config key, seeds) that overlaps."""
    pairs = overlapping_members([(key, seeds) for _, key, seeds in jobs])
    if pairs:
        i, j, shared = pairs[0]
        (a, _, seeds_a), (b, _, seeds_b) = jobs[i], jobs[j]
        raise MemberOverlapError(
            f"jobs {a} and {b} differ only in seed/num_seeds and share member seeds "
            f"{seed_ranges(shared)} (job {a}: {seed_ranges(seeds_a)}, job {b}: "
            f"{seed_ranges(seeds_b)}); a summary would count those members twice"
            + (f" ({len(pairs)} such pairs)" if len(pairs) > 1 else "")
        )


def collect(sweep_dir: Path) -> tuple[list[dict[str, Any]], list[str]]:
    """One row per job of ``sweep_dir`` and the override keys, in order of first appearance.

    Raises MemberOverlapError if two finished jobs, equal besides seed and num_seeds, share a
    member seed.
    """
    rows, keys, members = [], {}, []
    for num, job_dir in _job_dirs(sweep_dir):
        overrides_yaml = job_dir / ".hydra" / "overrides.yaml"
        lines = list(OmegaConf.load(overrides_yaml)) if overrides_yaml.exists() else []
        overrides = _parse_overrides([str(line) for line in lines])
        keys.update(dict.fromkeys(overrides))
        s = _read_summary(job_dir)
        ok = s is not None and all(
            k in s for k in ("success_rate", "failures", "final_value", "num_seeds", "wall_time")
        )
        outcome = {
            "status": "ok" if ok else "failed",
            "success_rate": s["success_rate"] if ok else None,
            "failures_median": statistics.median(s["failures"]) if ok else None,
            "final_value_median": statistics.median(s["final_value"]) if ok else None,
            "num_seeds": s["num_seeds"] if ok else None,
            "wall_time": s["wall_time"] if ok else None,
            "run_dir": str(job_dir.relative_to(sweep_dir)),
        }
        if ok:
            key = tuple(sorted((k, v) for k, v in overrides.items() if k not in MEMBER_KEYS))
            members.append((num if num is not None else job_dir.name, key, _member_seeds(s)))
        row = {"job": num, **overrides}
        # an override of num_seeds shares the outcome's column; a failed job keeps the override
        row.update({k: v for k, v in outcome.items() if v is not None or k not in row})
        rows.append(row)
    _refuse_overlaps(members)
    return rows, list(keys)


def swept_keys(rows: list[dict[str, Any]], keys: list[str]) -> list[str]:
    """The override keys whose value differs between jobs."""
    return [k for k in keys if len({r.get(k) for r in rows}) > 1]


def write_csv(rows: list[dict[str, Any]], keys: list[str], path: Path) -> None:
    """sweep_summary.csv: job, one column per override key, then the job's outcome."""
    from framework.outputs import atomic_write

    columns = ["job", *[k for k in keys if k not in METRIC_COLUMNS], *METRIC_COLUMNS]

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=columns, restval="", extrasaction="ignore")
            w.writeheader()
            w.writerows({k: ("" if v is None else v) for k, v in r.items()} for r in rows)

    atomic_write(path, write)


def _as_numbers(values: list[str]) -> list[float] | None:
    """``values`` as floats if every one is a finite number, else None."""
    try:
        nums = [float(v) for v in values]
    except (TypeError, ValueError):
        return None
    return nums if all(math.isfinite(x) for x in nums) else None


def write_png(rows: list[dict[str, Any]], keys: list[str], path: Path) -> None:
    """sweep_summary.png: success rate and median failures against the first swept key.

    One line per combination of the other swept keys; a failed job is a red dotted line.
    """
    from matplotlib.figure import Figure

    from framework.outputs import atomic_write

    swept = swept_keys(rows, keys)
    x_key = swept[0] if swept else "job"
    x_raw = [str(r.get(x_key, "")) for r in rows]
    nums = _as_numbers(x_raw)
    if nums is not None:
        x_of = dict(zip(x_raw, nums))
        ticks = sorted(set(x_of), key=x_of.get)
    else:
        ticks = list(dict.fromkeys(x_raw))
        x_of = {v: float(i) for i, v in enumerate(ticks)}

    fig = Figure(figsize=(7, 6), layout="constrained")
    ax_rate, ax_fail = fig.subplots(2, 1, sharex=True)
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        label = ", ".join(f"{k}={r.get(k, '')}" for k in swept[1:])
        groups.setdefault(label, []).append(r)
    for label, group in groups.items():
        ok = sorted((r for r in group if r["status"] == "ok"), key=lambda r: x_of[str(r[x_key])])
        xs = [x_of[str(r[x_key])] for r in ok]
        kw = {"marker": "o", "label": label or None}
        line = ax_rate.plot(xs, [r["success_rate"] for r in ok], **kw)[0]
        ax_fail.plot(xs, [r["failures_median"] for r in ok], color=line.get_color(), **kw)
    failed = [r for r in rows if r["status"] != "ok"]
    for i, r in enumerate(failed):
        for ax in (ax_rate, ax_fail):
            ax.axvline(
                x_of[str(r.get(x_key, ""))],
                color="red",
                linestyle=":",
                label="failed job" if i == 0 and ax is ax_rate else None,
            )

    ax_rate.set_ylabel("success rate")
    ax_rate.set_ylim(-0.05, 1.05)
    ax_fail.set_ylabel("failures per seed (median)")
    ax_fail.set_xlabel(x_key)
    ax_fail.set_xticks([x_of[t] for t in ticks], ticks, rotation=30 if nums is None else 0)
    for ax in (ax_rate, ax_fail):
        ax.grid(alpha=0.3)
    if any(groups) or failed:
        ax_rate.legend(fontsize="small")
    fixed = ", ".join(f"{k}={rows[0].get(k, '')}" for k in keys if k not in swept)
    title = f"sweep: {len(rows)} jobs, {len(failed)} failed"
    fig.suptitle(f"{title}\n{fixed}" if fixed else title, fontsize="medium")
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=100))


def write_sweep_summary(sweep_dir: Path) -> list[dict[str, Any]]:
    """Write sweep_summary.csv and sweep_summary.png into ``sweep_dir``; returns the rows.

    Raises MemberOverlapError, writing nothing, if jobs share members (:func:`collect`).
    """
    sweep_dir = Path(sweep_dir)
    rows, keys = collect(sweep_dir)
    write_csv(rows, keys, sweep_dir / CSV_NAME)
    if rows:
        write_png(rows, keys, sweep_dir / PNG_NAME)
    return rows


def _report(rows: list[dict[str, Any]], sweep_dir: Path) -> None:
    """Print the one line about a written summary."""
    failed = sum(r["status"] != "ok" for r in rows)
    print(f"sweep summary: {len(rows)} jobs, {failed} failed → {sweep_dir / CSV_NAME}")


def _write_and_report(sweep_dir: Path) -> None:
    """Write the summary files and print one line about them (or about why there are none)."""
    if not sweep_dir.is_dir():
        return
    try:
        rows = write_sweep_summary(sweep_dir)
    except MemberOverlapError as exc:
        print(f"sweep summary not written: {exc}")
        return
    _report(rows, sweep_dir)


def write_pending() -> None:
    """Write the summary of a multirun that started in this process but did not end normally."""
    global _pending
    sweep_dir, _pending = _pending, None
    if sweep_dir is not None:
        _write_and_report(sweep_dir)


class SweepSummary(Callback):
    """Hydra callback: writes the sweep summary when a multirun ends."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        """Remember the (resolved) sweep directory, so a failed sweep still gets its summary."""
        global _pending
        _pending = Path(str(config.hydra.sweep.dir)).absolute()

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        """Read every job directory of the sweep and write sweep_summary.csv/png."""
        global _pending
        _pending = None
        _write_and_report(Path(str(config.hydra.sweep.dir)).absolute())


def main(argv: list[str]) -> int:
    """``python -m framework.tools.sweep <sweep dir>``: a refused sweep is one line, exit 2."""
    from framework.tools.cli import UsageError, run_command

    def body() -> None:
        if len(argv) != 1 or not Path(argv[0]).is_dir():
            raise UsageError(f"usage: {PROG} <sweep dir>")
        sweep_dir = Path(argv[0]).absolute()
        try:
            rows = write_sweep_summary(sweep_dir)
        except MemberOverlapError as exc:
            raise UsageError(f"{exc}; nothing written") from exc
        _report(rows, sweep_dir)

    return run_command(PROG, body)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""The run's growing record, streamed to disk as the loop writes it.

Two arrays grow with the run: the per-step log [steps, m, columns] (metrics.csv's rows) and
the quantiles over members [S, 5, 3] (stats.csv's). A run with a directory keeps them there as
NumPy ``.npy`` files (:data:`LOG_NAME`, :data:`STATS_NAME`), memory-mapped: each step's rows
go into the file in place, and a checkpoint holds only the loop's step, the number of rows
written. So a checkpoint's size does not grow with the run, and resuming opens the files
again and writes on from that step (rows after it, from a run killed before its next
checkpoint, are written again). Without a directory (tests, benchmarks) the arrays live in
memory, and a resumed run's rows before its checkpoint are zeros.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

LOG_NAME, STATS_NAME = "metrics.npy", "stats.npy"


class RecordError(RuntimeError):
    """A run directory's record file cannot be continued."""


def open_record(path: Path | None, shape: tuple[int, ...], resume: bool) -> np.ndarray:
    """A float64 array of ``shape``: zeros in memory if ``path`` is None (or the array is
    empty), else the ``.npy`` file at ``path``, created (zeros) or, on ``resume``, reopened."""
    if path is None or 0 in shape:
        return np.zeros(shape, dtype=np.float64)
    if not resume:
        return np.lib.format.open_memmap(path, mode="w+", dtype=np.float64, shape=shape)
    try:
        record = np.load(path, mmap_mode="r+")
    except (OSError, ValueError) as exc:
        raise RecordError(f"{path}: cannot continue the run's record ({exc})") from None
    if record.shape != shape or record.dtype != np.float64:
        raise RecordError(
            f"{path}: holds {record.dtype}{list(record.shape)}, the run records "
            f"float64{list(shape)}"
        )
    return record


def sync(record: np.ndarray) -> None:
    """Write a file-backed record's changed pages to disk (before a checkpoint names them)."""
    if isinstance(record, np.memmap):
        record.flush()

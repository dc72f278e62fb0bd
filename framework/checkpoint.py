"""Checkpoints that survive ``kill -9``: atomic writes, one previous copy, safe loading.

``checkpoint.pt`` is written to a temporary file, fsynced and renamed into place; the one
it replaces is kept as ``checkpoint.prev.pt``. Loading uses ``torch.load(weights_only=True)``
(no pickled code runs) and falls back to the previous checkpoint when the newest one is
missing, truncated or corrupted.
"""

from __future__ import annotations

import os
import shutil
import warnings
from pathlib import Path

import torch

from framework.trainer import CHECKPOINT_FORMAT

NAME, PREVIOUS = "checkpoint.pt", "checkpoint.prev.pt"


class CheckpointError(RuntimeError):
    """No usable checkpoint in a run directory."""


def save_checkpoint(run_dir: Path, payload: dict) -> Path:
    """Write ``payload`` as ``run_dir/checkpoint.pt`` atomically, keeping the previous one."""
    path, tmp = run_dir / NAME, run_dir / f".{NAME}.tmp"
    torch.save(payload, tmp)
    with open(tmp, "rb+") as f:
        os.fsync(f.fileno())
    if path.exists():  # keep the previous one, while checkpoint.pt never stops existing
        link = run_dir / f".{PREVIOUS}.tmp"
        link.unlink(missing_ok=True)
        try:
            os.link(path, link)
        except OSError:  # a file system without hard links
            shutil.copy2(path, link)
        os.replace(link, run_dir / PREVIOUS)
    os.replace(tmp, path)
    dir_fd = os.open(run_dir, os.O_RDONLY)
    try:
        os.fsync(dir_fd)  # the renames themselves survive a crash
    finally:
        os.close(dir_fd)
    return path


def read_checkpoint(path: Path) -> dict:
    """One checkpoint file, checked; raises CheckpointError naming the file and the problem."""
    try:
        payload = torch.load(path, weights_only=True, map_location="cpu")
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no such file") from None
    except Exception as exc:  # truncated zip, bad CRC, a pickle that is not plain data, …
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CheckpointError(f"{path}: unreadable or corrupted checkpoint ({first})") from None
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path}: not a pinrl checkpoint of format {CHECKPOINT_FORMAT}")
    return payload


def load_checkpoint(run_dir: Path) -> tuple[dict, Path]:
    """The newest usable checkpoint of ``run_dir`` and its path (warns when falling back)."""
    problems = []
    for name in (NAME, PREVIOUS):
        try:
            payload = read_checkpoint(run_dir / name)
        except CheckpointError as exc:
            problems.append(str(exc))
            continue
        if problems:
            warnings.warn(f"{problems[0]}; using the previous checkpoint {name}", stacklevel=2)
        return payload, run_dir / name
    raise CheckpointError("; ".join(problems))

"""Writes that are complete or absent: write to a temporary file, fsync, rename into place.

A reader (or a crash) never sees a half-written output. :func:`atomic_write` is one file;
:func:`commit` moves several finished temporary files into place together (exports,
animations). Checkpoints add a kept previous copy on top (:mod:`framework.checkpoint`).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path


def fsync(path: Path) -> None:
    """Flush ``path``'s contents to disk."""
    with open(path, "rb+") as f:
        os.fsync(f.fileno())


def atomic_write(path: Path, write: Callable[[Path], object]) -> None:
    """Call ``write(tmp_path)``, fsync, then rename onto ``path``."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        write(tmp)
        fsync(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def commit(files: dict[Path, Path]) -> list[Path]:
    """Fsync every written temporary file, then rename each onto its target (target → tmp)."""
    for tmp in files.values():
        fsync(tmp)
    for target, tmp in files.items():
        os.replace(tmp, target)
    return list(files)

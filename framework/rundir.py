"""Run directories: one run per directory, and ``resume=DIR`` to continue one.

A run takes a directory by creating ``.pinrl.lock`` exclusively (holding its pid); a
directory that another live run holds, or that already holds results, is refused unless
``resume=`` names it. A lock left by a killed run is stale and is taken over on resume.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from omegaconf import OmegaConf

from framework.checkpoint import NAME, CheckpointError, load_checkpoint

LOCK = ".pinrl.lock"
RESULTS = ("summary.json", "metrics.csv", NAME)
RESUME_MAY_CHANGE = ("log.figures", "log.lqr_reference", "log.progress", "log.backend",
                     "log.scalars_every", "debug")  # fmt: skip
"""The fields that may change on resume: they change what is drawn or shown, not the run's
numbers nor the shape of what it records (log.members, log.stats_every and log.td_gram_every
size the arrays a checkpoint continues, so they may not)."""


def may_change_on_resume(override: str) -> bool:
    """Whether the override ``key=value`` (``+``/``~`` prefixes aside) sets a field of
    :data:`RESUME_MAY_CHANGE`."""
    return override.split("=", 1)[0].lstrip("+~") in RESUME_MAY_CHANGE


class RunDirError(RuntimeError):
    """A run directory cannot be used as asked."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@contextlib.contextmanager
def hold(run_dir: Path, resuming: bool):
    """Own ``run_dir`` for the duration of a run (raises RunDirError if it cannot)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    lock = run_dir / LOCK
    if not resuming and any((run_dir / r).exists() for r in RESULTS):
        raise RunDirError(
            f"run directory {run_dir} already holds results; pass resume={run_dir} to continue it"
        )
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            break
        except FileExistsError:
            try:
                pid = int(lock.read_text() or 0)
            except (OSError, ValueError):
                pid = 0
            if pid and _alive(pid) and pid != os.getpid():
                raise RunDirError(f"run directory {run_dir} is in use by process {pid}") from None
            lock.unlink(missing_ok=True)  # stale: its run was killed
    else:
        raise RunDirError(f"run directory {run_dir}: cannot take {LOCK}")
    with os.fdopen(fd, "w") as f:
        f.write(str(os.getpid()))
    try:
        yield run_dir
    finally:
        lock.unlink(missing_ok=True)


def resume_argv(argv: list[str]) -> list[str]:
    """Rewrite ``resume=DIR …`` into the run's own overrides plus ``hydra.run.dir=DIR``.

    Without ``resume=``, an explicit ``hydra.run.dir`` that already holds results is refused
    here, before Hydra writes its ``.hydra/`` files into it.
    """
    resume = [a for a in argv if a.startswith("resume=")]
    if not resume:
        for a in argv:
            if a.startswith("hydra.run.dir="):
                d = Path(a.split("=", 1)[1]).expanduser()
                if any((d / r).exists() for r in RESULTS):
                    raise RunDirError(
                        f"run directory {d} already holds results; pass resume={d} to continue it"
                    )
        return argv
    run_dir = Path(resume[-1].split("=", 1)[1]).expanduser().resolve()
    overrides_file = run_dir / ".hydra" / "overrides.yaml"
    if not overrides_file.is_file():
        raise RunDirError(f"resume={run_dir}: not a pinrl run directory (no .hydra/overrides.yaml)")
    if (run_dir / "summary.json").exists():
        raise RunDirError(f"resume={run_dir}: the run has already finished (summary.json exists)")
    try:
        load_checkpoint(run_dir)
    except CheckpointError as exc:
        raise RunDirError(f"resume={run_dir}: {exc}") from None
    saved = [
        str(o)
        for o in OmegaConf.load(overrides_file)
        if not (str(o).startswith(("resume=", "hydra.run.dir=")) or may_change_on_resume(str(o)))
    ]
    others = [a for a in argv if not a.startswith("resume=")]
    same_dir = [a for a in others if a.startswith("hydra.run.dir=")
                and Path(a.split("=", 1)[1]).expanduser().resolve() == run_dir]  # fmt: skip
    others = [a for a in others if a not in same_dir]
    changed = differing(saved, [a for a in others if not may_change_on_resume(a)])
    if changed:
        raise RunDirError(
            f"resume={run_dir} continues the run with its own config; "
            f"remove {' '.join(changed)} (only {', '.join(RESUME_MAY_CHANGE)} may change; "
            "the run's own values may be repeated)"
        )
    kept = [a for a in others if may_change_on_resume(a)]
    return [*saved, *kept, f"resume={run_dir}", f"hydra.run.dir={run_dir}"]


def differing(saved: list[str], others: list[str]) -> list[str]:
    """The overrides in ``others`` that change the config composed from ``saved``: re-running a
    command with ``resume=DIR`` appended repeats the run's own values, which are accepted."""
    if not others:
        return []
    from hydra import compose, initialize_config_module
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from framework.config import register_configs

    register_configs()

    def composed(overrides: list[str]):
        with initialize_config_module(config_module="conf", version_base="1.3"):
            cfg = compose("config", overrides=overrides)
        return OmegaConf.to_container(cfg, resolve=False)

    try:
        base = composed(saved)
    except (HydraException, OmegaConfBaseException):  # the run's own overrides fail now
        return others
    changed = []
    for a in others:
        try:
            same = composed([*saved, a]) == base
        except (HydraException, OmegaConfBaseException):  # not the run's own value
            same = False
        if not same:
            changed.append(a)
    return changed

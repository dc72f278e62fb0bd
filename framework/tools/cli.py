"""The one error path of every pinrl command: a user mistake is one line and exit status 2.

A command's body raises :class:`UsageError` (or one of pinrl's own input errors: a bad config
field, an unknown plugin name, an unusable run directory or checkpoint); :func:`run_command`
prints ``<prog>: error: <one line>`` on stderr and returns 2, before anything is written.
:class:`CommandParser` turns argparse's mistakes into the same line, without the usage block.
``PINRL_DEBUG=1`` (or ``debug=true`` for pinrl-train) re-raises with the traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from collections.abc import Callable

from hydra.errors import HydraException, MissingConfigException
from omegaconf.errors import (
    ConfigAttributeError,
    ConfigKeyError,
    OmegaConfBaseException,
    ValidationError,
)

from framework.checkpoint import CheckpointError
from framework.errors import ConfigError
from framework.registry import RegistryError
from framework.robot import RobotLoadError
from framework.rundir import RunDirError


class UsageError(Exception):
    """A mistake in a command's input (an option, a config, a run directory): one line."""


USER_ERRORS = (
    UsageError,
    ConfigError,
    RegistryError,
    RobotLoadError,
    RunDirError,
    CheckpointError,
    HydraException,
    OmegaConfBaseException,
)
"""The exceptions a command reports as one line: pinrl's input errors and Hydra's config
composition errors. Anything else is a bug and keeps its traceback."""


class CommandParser(argparse.ArgumentParser):
    """argparse whose mistakes raise :class:`UsageError` (one line, no usage block)."""

    def error(self, message: str):
        """Raise instead of printing usage and exiting."""
        raise UsageError(message)


def explain(exc: BaseException) -> str:
    """One line for a pinrl, Hydra or OmegaConf input error."""
    if isinstance(exc, USER_ERRORS[:6]):  # pinrl's own errors are one line already
        return str(exc)
    if isinstance(exc, MissingConfigException) and exc.missing_cfg_file:
        group, _, option = exc.missing_cfg_file.rpartition("/")
        return f"{group}={option!r} is unknown; available: {', '.join(exc.options or [])}"
    chain, e = [], exc
    while e is not None:
        chain.append(e)
        e = e.__cause__ or e.__context__
    for c in chain:
        if isinstance(c, OmegaConfBaseException) and getattr(c, "full_key", None):
            return _explain_omegaconf(c)
    first_lines = dict.fromkeys(str(c).strip().split("\n")[0] for c in chain)
    return ": ".join(m for m in first_lines if m) or type(exc).__name__


def _explain_omegaconf(exc: OmegaConfBaseException) -> str:
    """``field=value is invalid; allowed: <type>`` or ``field is not a config field; …``."""
    key, msg = exc.full_key, str(exc.msg).split("\n")[0]
    if isinstance(exc, ConfigAttributeError | ConfigKeyError):
        parent, _, _ = key.rpartition(".")
        typ = getattr(exc, "object_type", None)
        fields = (
            sorted(f.name for f in dataclasses.fields(typ)) if dataclasses.is_dataclass(typ) else []
        )
        where = f"fields of {parent or 'the top level'}" if fields else "see --cfg job"
        return f"{key} is not a config field; {where}: {', '.join(fields)}".rstrip(": ")
    if isinstance(exc, ValidationError) and "converted to " in msg:
        wanted = msg.rsplit("converted to ", 1)[1]
        return f"{key}={exc.value!r} is invalid; allowed: a value of type {wanted}"
    return f"{key}: {msg}"


def debugging() -> bool:
    """True if ``PINRL_DEBUG`` asks for tracebacks instead of one-line errors."""
    return os.environ.get("PINRL_DEBUG", "") not in ("", "0", "false")


def report(prog: str, exc: BaseException) -> int:
    """Print ``<prog>: error: <one line>`` on stderr; the exit status, 2."""
    print(f"{prog}: error: {explain(exc)}", file=sys.stderr)
    return 2


def run_command(prog: str, body: Callable[[], int | None], debug: bool | None = None) -> int:
    """Run a command's ``body``; a user error becomes one line and exit status 2."""
    try:
        return body() or 0
    except USER_ERRORS as exc:
        if debugging() if debug is None else debug:
            raise
        return report(prog, exc)


def positive_int(text: str) -> int:
    """argparse type of counts (``--seeds``, ``--batch``): an integer ≥ 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is invalid; allowed: an integer ≥ 1")
    return value


def positive_ints(text: str) -> list[int]:
    """argparse type of a comma list of counts (``--env-batches 1,1024``): integers ≥ 1."""
    return [positive_int(x) for x in text.split(",")]

"""The console scripts of pyproject.toml: each sets the process's OpenMP policy, then runs its
command's ``main``.

The command's module is imported only after the policy is set: importing it starts torch's and
Pinocchio's OpenMP runtimes, which read the policy once. This module imports nothing heavy, and
importing it (or ``framework``) changes nothing.
"""

from __future__ import annotations

import importlib
import os


def set_omp_wait_policy() -> None:
    """``OMP_WAIT_POLICY=PASSIVE`` unless set: call it before torch or pinocchio is imported."""
    # torch and Pinocchio each bring an OpenMP runtime. With the default (active, spinning) wait
    # policy the idle threads of one spin while the other's parallel region waits for a core:
    # measured here, a 64-seed run took 10x longer. Passive waiting must be set before either
    # runtime starts, i.e. before torch or pinocchio is imported; a user's own setting wins.
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def run(module: str) -> int | None:
    """Set the policy, then run ``framework.tools.<module>.main()``; its exit status."""
    set_omp_wait_policy()
    return importlib.import_module(f"framework.tools.{module}").main()


def train() -> int | None:
    """``pinrl-train``."""
    return run("train")


def bench() -> int | None:
    """``pinrl-bench``."""
    return run("bench")


def gamma_study() -> int | None:
    """``pinrl-gamma-study``."""
    return run("gamma_study")


def ablation() -> int | None:
    """``pinrl-ablation``."""
    return run("ablation")


def disturbance() -> int | None:
    """``pinrl-disturbance``."""
    return run("disturbance")


def soften() -> int | None:
    """``pinrl-soften``."""
    return run("soften")


def linearize() -> int | None:
    """``pinrl-linearize``."""
    return run("linearize")


def equations() -> int | None:
    """``pinrl-equations``."""
    return run("equations")


def export() -> int | None:
    """``pinrl-export``."""
    return run("export")


def animate() -> int | None:
    """``pinrl-animate``."""
    return run("animate")


def evaluate() -> int | None:
    """``pinrl-eval``."""
    return run("evaluate")


def presets() -> int | None:
    """``pinrl-presets``."""
    return run("presets")


def baseline() -> int | None:
    """``pinrl-baseline``."""
    return run("baseline")

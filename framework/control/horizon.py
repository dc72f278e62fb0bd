"""The evaluation's horizon, held against the robot's own time scale.

A start is *held* if the closed loop does not fail within ``eval.seconds``. A horizon shorter
than the time a deviation takes to grow holds every start, whatever the controller: one
control period of an inverted pendulum fails nothing. So the horizon must span at least
:data:`MIN_PERIODS` control periods and :data:`MIN_TIME_SCALES` of the robot's time scale τ
(:func:`time_scale`).
"""

from __future__ import annotations

import numpy as np

from framework.errors import ConfigError

MIN_PERIODS = 10
"""The horizon spans at least this many control periods."""
MIN_TIME_SCALES = 3
"""… and at least this many time scales τ: a deviation along the slowest unstable mode grows
e³ ≈ 20-fold."""
SLOWEST_RATE = 1e-3
"""Modes with |λ| below this (1/s: time scales over 1000 s) are left out of τ. A joint gravity
does not load (a horizontal arm's, a wrist's) is a double integrator, whose zero eigenvalues
come out of a Jordan block's rounding at up to ~1e-5; no evaluation horizon would see them."""


def time_scale(robot) -> tuple[float, str] | None:
    """(τ in s, what it is): 1/Re λ of the slowest unstable mode of the open-loop linearisation at
    the robot's equilibrium (the time a small deviation along it takes to grow e-fold); without an
    unstable mode, 1/|λ| of its slowest moving one (modes slower than :data:`SLOWEST_RATE` left
    out); None where the robot cannot be linearised
    (the LQR's design target is used for robots with a linear surrogate) or nothing moves."""
    from framework.control.linearize import linearize
    from framework.control.lqr import design_target

    try:
        eig = linearize(design_target(robot)[0]).eigenvalues()
    except (ValueError, np.linalg.LinAlgError):
        return None
    growing = eig.real[eig.real > SLOWEST_RATE]
    if len(growing):
        return float(1.0 / growing.min()), "its slowest unstable mode's e-folding time"
    moving = np.abs(eig)[np.abs(eig) > SLOWEST_RATE]
    return (float(1.0 / moving.min()), "1/|λ| of its slowest mode") if len(moving) else None


def min_horizon(robot, dt: float) -> tuple[float, str]:
    """(the shortest horizon in s, the rule as words) for ``robot`` at control period ``dt``."""
    scale = time_scale(robot)
    periods = MIN_PERIODS * dt
    if scale is None:
        return periods, f"{MIN_PERIODS} control periods of {dt:g} s"
    tau, what = scale
    rule = (
        f"{MIN_PERIODS} control periods of {dt:g} s and {MIN_TIME_SCALES} time scales "
        f"τ = {tau:.3g} s of {robot.cfg.name} ({what})"
    )
    return max(periods, MIN_TIME_SCALES * tau), rule


def check_horizon(seconds: float, robot, dt: float) -> int:
    """The horizon's control steps; ConfigError naming ``eval.seconds`` if it is too short."""
    shortest, rule = min_horizon(robot, dt)
    steps = max(1, round(seconds / dt))
    if steps * dt < shortest * (1 - 1e-9):
        raise ConfigError("eval.seconds", seconds, f"≥ {shortest:.3g} s ({rule})")
    goal = robot.goal_seconds
    if goal is not None and not steps * dt >= goal + shortest * (1 - 1e-9):
        need = f"≥ {goal + shortest:.3g} s: the goal's {goal:g} s to reach it, then"
        raise ConfigError("eval.seconds", seconds, f"{need} {shortest:.3g} s ({rule}) held")
    return steps

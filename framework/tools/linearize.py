"""``pinrl-linearize``: A, B of the robot at its equilibrium, their eigenvalues, and the LQR's.

The linearisation itself is :mod:`framework.control.linearize`; this module is the command
(and the one-line-error parser the other model commands share).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from framework.control.linearize import Linearization, linearize
from framework.tools.cli import CommandParser, UsageError, run_command

PROG = "pinrl-linearize"


# --- console scripts ----------------------------------------------------------------------------
def parser(prog: str, description: str) -> CommandParser:
    """A parser taking Hydra-style overrides (``robot=pendulum``) as positional arguments."""
    p = CommandParser(prog=prog, description=description)
    p.add_argument("overrides", nargs="*", help="Hydra overrides of conf/config.yaml")
    return p


def load(overrides: list[str]):
    """(cfg, robot, learner) of ``overrides``; config mistakes raise pinrl's input errors.

    ``learner`` is a bound learner (one member) if the configured one is a
    :attr:`~framework.learner.Learner.linear_feedback` (LQR), else None: only the robot and
    ``env.dt`` are needed to linearise, so the RBF learner's grid need not fit the robot.
    """
    from framework.config import compose_train_config
    from framework.learner import LEARNERS
    from framework.robot import make_robot

    cfg = dataclasses.replace(compose_train_config(overrides), num_seeds=1)
    robot, learner = make_robot(cfg.robot), None
    if LEARNERS.get(cfg.learner.name).linear_feedback:
        from framework.trainer import build

        env, learner = build(cfg)  # build binds the learner to the env
    return cfg, robot, learner


def format_matrix(m: np.ndarray) -> str:
    """A matrix as aligned rows of numbers (6 significant digits)."""
    with np.printoptions(precision=6, suppress=True, linewidth=100, floatmode="maxprec"):
        return np.array2string(np.asarray(m), separator=", ")


def format_eigenvalues(values: np.ndarray) -> str:
    """Comma-separated eigenvalues, a ± bj only where the imaginary part is non-zero."""

    def one(z: complex) -> str:
        if abs(z.imag) <= 1e-12 * max(1.0, abs(z)):
            return f"{z.real:.6g}"
        return f"{z.real:.6g}{z.imag:+.6g}j"

    return ", ".join(one(complex(z)) for z in values)


def stability(lin: Linearization) -> str:
    """One line: how many modes are unstable in continuous and in discrete time."""
    n_c = int((lin.eigenvalues().real > 1e-12).sum())
    text = f"{n_c} eigenvalue(s) of A with Re > 0"
    if lin.Ad is not None:
        n_d = int((np.abs(lin.discrete_eigenvalues()) > 1 + 1e-12).sum())
        text += f", {n_d} of Ad with |z| > 1"
    if n_c:
        return text + ": unstable"
    stable = bool((lin.eigenvalues().real < -1e-12).all())
    return text + (": asymptotically stable" if stable else ": eigenvalues on the imaginary axis")


def report(cfg, robot, lin: Linearization, learner=None) -> str:
    """The text ``pinrl-linearize`` prints; with ``learner=lqr`` also the gain and closed loop."""
    lines = [
        f"robot={cfg.robot.name}, dt={lin.dt} s (zero-order hold), nq={robot.model.nq}",
        f"x = ({', '.join(robot.state_names())}), u = ({', '.join(robot.action_names())})",
        f"equilibrium: q_eq = {format_matrix(lin.q_eq)}, v_eq = {format_matrix(lin.v_eq)}, "
        f"tau_eq = {format_matrix(lin.tau_eq)}",
    ]
    for name in ("A", "B", "Ad", "Bd"):
        lines += [f"{name} =", format_matrix(getattr(lin, name))]
    lines += [
        f"eigenvalues of A:  {format_eigenvalues(lin.eigenvalues())}",
        f"eigenvalues of Ad: {format_eigenvalues(lin.discrete_eigenvalues())}",
        stability(lin),
    ]
    if learner is not None:
        lines += [
            f"LQR gain K ({'discrete' if getattr(cfg.learner, 'discrete', True) else 'continuous'}"
            " Riccati), "
            "u = u_eq - K (x - x_eq):",
            format_matrix(learner.gain.numpy()),
            f"closed-loop eigenvalues of Ad - Bd K: "
            f"{format_eigenvalues(learner.closed_loop_eigenvalues())}",
        ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Console entry point of ``pinrl-linearize``: print A, B, Ad, Bd and their eigenvalues."""
    return run_command(PROG, lambda: _main(argv))


def _main(argv: list[str] | None) -> None:
    p = parser(PROG, "Linearise the configured robot at its equilibrium (A, B, Ad, Bd).")
    p.add_argument("--json", metavar="PATH", help="also write the matrices as JSON")
    args = p.parse_args(argv)
    cfg, robot, learner = load(args.overrides)
    try:
        lin = linearize(robot, dt=cfg.env.dt)
    except ValueError as exc:  # e.g. an equilibrium that needs torque on a passive joint
        raise UsageError(f"robot {cfg.robot.name!r} cannot be linearised: {exc}") from None
    print(report(cfg, robot, lin, learner))
    if args.json:
        names = {"state_names": robot.state_names(), "action_names": robot.action_names()}
        out = {"robot": cfg.robot.name, **names, **lin.to_dict()}
        if learner is not None:
            out["lqr_gain"] = learner.gain.tolist()
        path = Path(args.json)
        try:
            path.write_text(json.dumps(out, indent=2) + "\n")
        except OSError as exc:
            raise UsageError(f"--json={args.json!r} cannot be written ({exc.strerror})") from exc
        print(f"-> {path}")

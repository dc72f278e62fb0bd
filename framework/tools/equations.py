"""``pinrl-equations``: a markdown report of a robot's equations of motion, numeric and symbolic.

Pinocchio's form is M(q) v̇ + b(q, v) = τ, b = C(q, v)v + g(q): M from CRBA (``pin.crba``), b from
``pin.nonLinearEffects``, g from ``pin.computeGeneralizedGravity``; the linearisation at the
equilibrium from framework/control/linearize.py. For a point mass on one revolute joint about y (the
seed paper's pendulum, sec. III) the same quantities are also derived with sympy from the
Lagrangian, which is what MapleSim showed the paper's authors.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import sympy as sp  # always there: torch requires it (the equations extra only says who uses it)

from framework.control.linearize import Linearization, equilibrium, linearize
from framework.tools.cli import UsageError, run_command
from framework.tools.linearize import (
    format_eigenvalues,
    format_matrix,
    load,
    parser,
    stability,
)

PROG = "pinrl-equations"
POSTURE_DQ, POSTURE_V = 0.1, 0.5
"""The second posture: q = q_eq + 0.1 per joint (within the position limits), v = 0.5 per joint."""


@dataclass
class Terms:
    """M(q), b(q, v), g(q) of M v̇ + b = τ at one state."""

    q: np.ndarray
    v: np.ndarray
    M: np.ndarray
    b: np.ndarray
    g: np.ndarray


def dynamics_terms(model: pin.Model, q: np.ndarray, v: np.ndarray) -> Terms:
    """CRBA mass matrix, non-linear effects and generalized gravity at (q, v)."""
    data = model.createData()
    m = pin.crba(model, data, q).copy()
    m = np.triu(m) + np.triu(m, 1).T  # older Pinocchio fills the upper triangle only
    b = pin.nonLinearEffects(model, data, q, v).copy()
    g = pin.computeGeneralizedGravity(model, data, q).copy()
    return Terms(q, v, m, b, g)


def second_posture(model: pin.Model, q_eq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """q = q_eq + 0.1 per joint, clipped to the position limits; v = 0.5 per joint (b ≠ g)."""
    q = np.clip(q_eq + POSTURE_DQ, model.lowerPositionLimit, model.upperPositionLimit)
    return q, np.full(model.nv, POSTURE_V)


# --- the pendulum, symbolically ------------------------------------------------------------------
@dataclass
class PendulumSymbolic:
    """The point-mass pendulum from its Lagrangian (x = 0 upright, joint about y)."""

    m: sp.Symbol
    l: sp.Symbol  # noqa: E741 (the paper's symbol)
    g: sp.Symbol
    x: sp.Symbol
    xdot: sp.Symbol
    u: sp.Symbol
    lagrangian: sp.Expr
    eom: sp.Eq
    """m l² ẍ = m g l sin x + u."""
    M: sp.Expr
    gravity: sp.Expr
    """Pinocchio's g(q) = ∂V/∂x = −m g l sin x."""
    bias: sp.Expr
    """b(q, v) = C v + g: no Coriolis term for one joint, so b = g."""
    xddot: sp.Expr
    A: sp.Matrix
    """∂f/∂x of f = (ẋ, ẍ), a function of x."""
    B: sp.Matrix
    A_eq: sp.Matrix
    eigenvalues: list[sp.Expr]


def pendulum_symbolic() -> PendulumSymbolic:
    """Euler–Lagrange for a mass m at distance l, rotated by x about y: d/dt ∂L/∂ẋ − ∂L/∂x = u."""
    m, l, g = sp.symbols("m l g", positive=True)  # noqa: E741
    t, u = sp.Symbol("t"), sp.Symbol("u")
    xt = sp.Function("x")(t)
    x, xdot, xddot = sp.symbols("x xdot xddot")
    p = sp.Matrix([l * sp.sin(xt), 0, l * sp.cos(xt)])  # R_y(x)·(0, 0, l): x = 0 upright
    kinetic = sp.simplify(m * p.diff(t).dot(p.diff(t)) / 2)  # T = ½ m l² ẋ²
    potential = m * g * p[2]  # V = m g l cos x
    lag = kinetic - potential
    lhs = sp.diff(lag.diff(xt.diff(t)), t) - lag.diff(xt)

    def plain(e):
        return e.subs(xt.diff(t, 2), xddot).subs(xt.diff(t), xdot).subs(xt, x)

    lhs = sp.expand(sp.simplify(plain(lhs)))  # m l² ẍ − m g l sin x
    mass = sp.simplify(lhs.coeff(xddot))
    bias = sp.simplify(lhs - mass * xddot)
    gravity = sp.simplify(plain(potential.diff(xt)))
    acc = sp.solve(sp.Eq(lhs, u), xddot)[0]
    f = sp.Matrix([xdot, acc])
    a = f.jacobian([x, xdot])
    a_eq = a.subs(x, 0)
    return PendulumSymbolic(
        m=m, l=l, g=g, x=x, xdot=xdot, u=u,
        lagrangian=plain(lag), eom=sp.Eq(mass * xddot, sp.expand(mass * xddot - lhs + u)),
        M=mass, gravity=gravity, bias=bias, xddot=sp.expand(acc),
        A=a, B=f.jacobian([u]), A_eq=a_eq, eigenvalues=list(a_eq.eigenvals()),
    )  # fmt: skip


def pendulum_parameters(model: pin.Model) -> tuple[float, float, float] | None:
    """(m, l, g) for a point mass on one revolute-y joint under gravity along −z, else None."""
    if model.njoints != 2 or model.joints[1].shortname() != "JointModelRY":
        return None
    inertia, placement = model.inertias[1], model.jointPlacements[1]
    gravity = model.gravity.linear
    lever = inertia.lever
    point_mass = np.allclose(inertia.inertia, 0) and np.allclose(lever[:2], 0)
    if not (point_mass and placement.isIdentity() and np.allclose(gravity[:2], 0)):
        return None
    return float(inertia.mass), float(lever[2]), float(-gravity[2])


def evaluate_pendulum(sym: PendulumSymbolic, params, x: float, xdot: float) -> dict:
    """The symbolic M, g, b, A, B (at x, ẋ) and the equilibrium eigenvalues, as numbers."""
    m, l, g = params  # noqa: E741
    subs = {sym.m: m, sym.l: l, sym.g: g, sym.x: x, sym.xdot: xdot}

    def num(e) -> np.ndarray:
        return np.array(sp.Matrix(e).subs(subs).evalf(), dtype=np.float64)

    eig = np.array([complex(sp.N(e.subs(subs))) for e in sym.eigenvalues])
    return {
        "M": num([[sym.M]]),
        "g": num([sym.gravity]).reshape(1),
        "b": num([sym.bias]).reshape(1),
        "A": num(sym.A),
        "B": num(sym.B),
        "eigenvalues": eig[np.argsort(-eig.real)],
    }


# --- the report ----------------------------------------------------------------------------------
def _block(name: str, value) -> list[str]:
    return [f"{name} =", "```text", format_matrix(value), "```"]


def _terms_section(title: str, terms: Terms, how: str) -> list[str]:
    lines = [f"## {title}", "", how, ""]
    lines += [f"q = `{format_matrix(terms.q)}`, v = `{format_matrix(terms.v)}`", ""]
    lines += _block("M(q) (`pin.crba`)", terms.M)
    lines += _block("b(q, v) = C(q, v)v + g(q) (`pin.nonLinearEffects`)", terms.b)
    lines += _block("g(q) (`pin.computeGeneralizedGravity`)", terms.g)
    return lines + [""]


def _linearization_section(lin: Linearization) -> list[str]:
    lines = [
        "## Linearisation at the equilibrium",
        "",
        "x = (q, v), u = τ: ẋ ≈ A δx + B δu from Pinocchio's ABA derivatives; (Ad, Bd) the "
        f"zero-order hold over dt = {lin.dt} s (τ held over the control period, as in the env).",
        "",
        f"τ_eq = `{format_matrix(lin.tau_eq)}`",
        "",
    ]
    for name in ("A", "B", "Ad", "Bd"):
        lines += _block(name, getattr(lin, name))
    lines += [
        "",
        f"- eigenvalues of A: {format_eigenvalues(lin.eigenvalues())}",
        f"- eigenvalues of Ad: {format_eigenvalues(lin.discrete_eigenvalues())}",
        f"- {stability(lin)}",
        "",
    ]
    return lines


def _pendulum_section(model: pin.Model, params, postures: list[Terms]) -> list[str]:
    sym = pendulum_symbolic()
    tex = sp.latex
    m, l, g = params  # noqa: E741
    lines = [
        "## Symbolic (point-mass pendulum, sympy)",
        "",
        "A mass m at distance l from a revolute joint about y, x = 0 upright: the mass sits at "
        "p = (l sin x, 0, l cos x).",
        "",
        f"$$T = {tex(sp.Rational(1, 2) * sym.m * sym.l**2 * sym.xdot**2)}, \\quad "
        f"V = {tex(sym.m * sym.g * sym.l * sp.cos(sym.x))}, \\quad L = T - V = "
        f"{tex(sym.lagrangian)}$$",
        "",
        "Euler–Lagrange, $\\frac{d}{dt}\\frac{\\partial L}{\\partial \\dot x} - "
        "\\frac{\\partial L}{\\partial x} = u$, gives the paper's equation (sec. III):",
        "",
        f"$${tex(sym.eom.lhs)} = {tex(sym.eom.rhs)}$$",
        "",
        f"so in Pinocchio's form M ẍ + b = u: $M = {tex(sym.M)}$, $g(x) = \\partial V/\\partial x "
        f"= {tex(sym.gravity)}$, $b = g$ (one joint: no Coriolis term), "
        f"$\\ddot x = {tex(sym.xddot)}$.",
        "",
        f"Linearised, $A(x) = {tex(sym.A)}$, $B = {tex(sym.B)}$; at x = 0: "
        f"$A = {tex(sym.A_eq)}$, eigenvalues "
        f"${', '.join(tex(e) for e in sym.eigenvalues)}$ (one unstable).",
        "",
        f"With the model's numbers m = {m:g} kg, l = {l:g} m, g = {g:g} m/s², against Pinocchio:",
        "",
        "| posture | quantity | sympy | Pinocchio | abs. difference |",
        "| --- | --- | ---: | ---: | ---: |",
    ]
    for name, terms in zip(("equilibrium", "second"), postures):
        num = evaluate_pendulum(sym, params, float(terms.q[0]), float(terms.v[0]))
        lin = linearize(model, q_eq=terms.q, v_eq=terms.v, tau_eq=np.zeros(1))
        pinocchio = {"M": terms.M, "g": terms.g, "b": terms.b, "A": lin.A, "B": lin.B}
        if name == "equilibrium":
            pinocchio["eigenvalues"] = linearize(model, q_eq=terms.q).eigenvalues()
        for key, ref in pinocchio.items():
            diff = float(np.abs(np.asarray(num[key]) - np.asarray(ref)).max())
            row = [_short(num[key], key), _short(ref, key)]
            lines.append(f"| {name} | {key} | `{row[0]}` | `{row[1]}` | {diff:.1e} |")
    return lines + [""]


def _short(value, key: str) -> str:
    if key == "eigenvalues":
        return format_eigenvalues(np.asarray(value).reshape(-1))
    return format_matrix(value).replace("\n", "")


def equations_report(cfg, robot) -> str:
    """The markdown report of ``pinrl-equations`` for ``robot`` at the control period cfg.env.dt."""
    model = robot.model
    eq = equilibrium(robot)
    q2, v2 = second_posture(model, eq.q)
    postures = [dynamics_terms(model, eq.q, eq.v), dynamics_terms(model, q2, v2)]
    joints = ", ".join(
        f"{model.names[i]} ({model.joints[i].shortname()})" for i in range(1, model.njoints)
    )
    lines = [
        f"# Equations of motion: robot `{cfg.robot.name}`",
        "",
        f"Model `{model.name}`: nq = nv = {model.nv}; joints: {joints}; gravity "
        f"`{format_matrix(model.gravity.linear)}` m/s². Pinocchio's form: "
        "M(q) v̇ + b(q, v) = τ with b = C(q, v)v + g(q).",
        "",
    ]
    lines += _terms_section(
        "At the equilibrium",
        postures[0],
        "`robot.equilibrium()` if the robot defines it, else the neutral configuration "
        "(`pin.neutral`, all zeros for revolute joints) at rest.",
    )
    lines += _terms_section(
        "At a second posture",
        postures[1],
        f"q = q_eq + {POSTURE_DQ} per joint (clipped to the position limits), v = {POSTURE_V} "
        "per joint, so that b includes the velocity terms.",
    )
    if robot.linearizable:
        lines += _linearization_section(linearize(robot, dt=cfg.env.dt))
    else:
        lines += ["## Linearisation", "", "(None: the robot's stepper adds contacts that the "
                  "model's ABA, and so its linearisation, do not have.)", ""]  # fmt: skip
    params = pendulum_parameters(model)
    if params is not None:
        lines += _pendulum_section(model, params, postures)
    else:
        lines += ["(No symbolic section: it covers a point mass on one revolute-y joint.)", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Console entry point of ``pinrl-equations``: the report to stdout or ``--out``."""
    return run_command(PROG, lambda: _main(argv))


def _main(argv: list[str] | None) -> None:
    p = parser(PROG, "Markdown report of the configured robot's equations of motion.")
    p.add_argument("--out", metavar="PATH", help="write the report here instead of stdout")
    args = p.parse_args(argv)
    cfg, robot, _ = load(args.overrides)
    text = equations_report(cfg, robot)
    if not args.out:
        print(text)
        return
    try:
        Path(args.out).write_text(text + "\n")
    except OSError as exc:
        raise UsageError(f"--out={args.out!r} cannot be written ({exc.strerror})") from exc
    print(f"-> {args.out}")

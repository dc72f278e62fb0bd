"""pinrl-equations: the pendulum's Lagrangian derivation against Pinocchio, and the report."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
import sympy as sp

from framework.control.linearize import equilibrium, linearize
from framework.robot import ROBOTS, make_robot
from framework.tools.equations import (
    dynamics_terms,
    evaluate_pendulum,
    main,
    pendulum_parameters,
    pendulum_symbolic,
    second_posture,
)

G = 9.81


@pytest.fixture(scope="module")
def sym():
    return pendulum_symbolic()


@pytest.fixture(scope="module")
def pendulum():
    return make_robot(ROBOTS.get("pendulum").config_class())


def test_lagrangian_gives_the_papers_equation(sym):
    """m l² ẍ = m g l sin x + u (sec. III); M = m l², g(x) = −m g l sin x, ±√(g/l)."""
    m, l, g, x, u = sym.m, sym.l, sym.g, sym.x, sym.u  # noqa: E741
    assert sp.simplify(sym.eom.lhs - m * l**2 * sp.Symbol("xddot")) == 0
    assert sp.simplify(sym.eom.rhs - (m * g * l * sp.sin(x) + u)) == 0
    assert sp.simplify(sym.M - m * l**2) == 0
    assert sp.simplify(sym.gravity + m * g * l * sp.sin(x)) == 0
    assert sp.simplify(sym.bias - sym.gravity) == 0
    assert sp.simplify(sym.A_eq - sp.Matrix([[0, 1], [g / l, 0]])) == sp.zeros(2, 2)
    assert sp.simplify(sym.B - sp.Matrix([[0], [1 / (m * l**2)]])) == sp.zeros(2, 1)
    assert {sp.simplify(e**2) for e in sym.eigenvalues} == {g / l}


def test_model_is_recognised_as_a_point_mass_pendulum(pendulum):
    assert pendulum_parameters(pendulum.model) == (1.0, 1.0, G)
    assert pendulum_parameters(pin.buildSampleModelManipulator()) is None


@pytest.mark.parametrize("x,xdot", [(0.0, 0.0), (0.1, 0.5), (-0.27, 1.3), (2.5, -3.0)])
def test_symbolic_expressions_equal_pinocchio(sym, pendulum, x, xdot):
    model = pendulum.model
    num = evaluate_pendulum(sym, pendulum_parameters(model), x, xdot)
    terms = dynamics_terms(model, np.array([x]), np.array([xdot]))
    np.testing.assert_allclose(num["M"], terms.M, atol=1e-12)
    np.testing.assert_allclose(num["g"], terms.g, atol=1e-12)
    np.testing.assert_allclose(num["b"], terms.b, atol=1e-12)
    np.testing.assert_allclose(num["g"], [-G * math.sin(x)], atol=1e-12)
    lin = linearize(model, q_eq=[x], v_eq=[xdot], tau_eq=[0.3])
    np.testing.assert_allclose(num["A"], lin.A, atol=1e-12)
    np.testing.assert_allclose(num["B"], lin.B, atol=1e-12)
    np.testing.assert_allclose(num["eigenvalues"], linearize(model).eigenvalues(), atol=1e-12)


def test_second_posture_is_documented_and_within_limits(pendulum):
    model = pendulum.model
    q, v = second_posture(model, equilibrium(model).q)
    np.testing.assert_allclose(q, [0.1])
    np.testing.assert_allclose(v, [0.5])
    far = second_posture(model, np.array([3.1]))[0]
    assert far.item() == pytest.approx(model.upperPositionLimit.item())


def test_report_of_the_pendulum(tmp_path, capsys):
    out = tmp_path / "eq.md"
    main(["robot=pendulum", "--out", str(out)])
    text = out.read_text()
    for heading in ("# Equations of motion: robot `pendulum`", "## At the equilibrium",
                    "## At a second posture", "## Linearisation at the equilibrium",
                    "## Symbolic (point-mass pendulum, sympy)"):  # fmt: skip
        assert heading in text
    assert "l^{2} m \\ddot{x} = g l m \\sin{\\left(x \\right)} + u" in text
    assert "eigenvalues of A: 3.13209, -3.13209" in text
    rows = [r for r in text.splitlines() if r.startswith(("| equilibrium |", "| second |"))]
    assert len(rows) == 11
    assert all(float(r.rstrip(" |").rsplit("|", 1)[1]) <= 1e-12 for r in rows)


def test_report_for_every_robot(robot_name, capsys):
    main([f"robot={robot_name}"])
    text = capsys.readouterr().out
    linearizable = make_robot(ROBOTS.get(robot_name).config_class()).linearizable
    heading = "## Linearisation at the equilibrium" if linearizable else (
        "(None: the robot's stepper adds contacts")  # fmt: skip
    assert f"robot `{robot_name}`" in text and heading in text


def test_bad_input_is_one_line(capsys):
    assert main(["robot=unicycle"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pinrl-equations: error: robot='unicycle' is unknown")
    assert err.count("\n") == 1

"""Linearisation (A, B), its zero-order hold (Ad, Bd) and pinrl-linearize."""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest
import torch

from framework.configuration import ConfigurationSpace
from framework.control.linearize import equilibrium, linearize, zero_order_hold
from framework.dynamics import Dynamics
from framework.env import PinocchioEnv
from framework.robot import ROBOTS, make_robot
from framework.tools.linearize import main

G = 9.81


def robot(name="pendulum"):
    return make_robot(ROBOTS.get(name).config_class())


def finite_difference_ab(model, q, v, tau, eps=1e-6):
    """Central differences of ẋ = (v, ABA(q ⊕ δq, v, τ)) at δq = 0 through framework.dynamics,
    on the tangent state x = (δq, v) (linearize's: (q ⊖ q_eq)˙ = v; q ⊕ δq = q + δq in a
    vector space)."""
    nv = model.nv
    dyn, space = Dynamics(model, batch_size=1), ConfigurationSpace(model)

    def f(x, u):
        acc = dyn.acceleration(space.integrate(q[None], x[None, :nv]), x[None, nv:], u[None])[0]
        return np.concatenate((x[nv:], acc))

    x0 = np.concatenate((np.zeros(nv), v))
    A = np.stack([(f(x0 + e, tau) - f(x0 - e, tau)) / (2 * eps) for e in eps * np.eye(2 * nv)], 1)
    B = np.stack([(f(x0, tau + e) - f(x0, tau - e)) / (2 * eps) for e in eps * np.eye(nv)], 1)
    return A, B


def rk4_linear(A, B, x, u, dt, n):
    """n RK4 steps of ẋ = Ax + Bu with u held: a fine reference for the zero-order hold."""
    h = dt / n
    for _ in range(n):
        k1 = A @ x + B @ u
        k2 = A @ (x + 0.5 * h * k1) + B @ u
        k3 = A @ (x + 0.5 * h * k2) + B @ u
        k4 = A @ (x + h * k3) + B @ u
        x = x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_pendulum_by_hand():
    """m l² ẍ = m g l sin x + u, m = l = 1: A = [[0, 1], [g/l, 0]], B = [[0], [1]], λ = ±√g."""
    lin = linearize(robot(), dt=0.01)
    np.testing.assert_allclose(lin.A, [[0.0, 1.0], [G, 0.0]], atol=1e-12)
    np.testing.assert_allclose(lin.B, [[0.0], [1.0]], atol=1e-12)
    np.testing.assert_allclose(lin.eigenvalues(), [math.sqrt(G), -math.sqrt(G)], atol=1e-12)
    assert (lin.eigenvalues().real > 0).sum() == 1  # upright is unstable
    assert (np.abs(lin.discrete_eigenvalues()) > 1).sum() == 1
    np.testing.assert_array_equal(lin.x_eq, [0.0, 0.0])
    np.testing.assert_array_equal(lin.tau_eq, [0.0])


def test_pendulum_zero_order_hold_closed_form():
    """e^{A dt} = [[cosh ωdt, sinh ωdt / ω], [ω sinh ωdt, cosh ωdt]], ω = √g; Bd = ∫ e^{As} ds B."""
    dt, w = 0.01, math.sqrt(G)
    lin = linearize(robot(), dt=dt)
    c, s = math.cosh(w * dt), math.sinh(w * dt)
    np.testing.assert_allclose(lin.Ad, [[c, s / w], [w * s, c]], rtol=1e-13)
    np.testing.assert_allclose(lin.Bd, [[(c - 1) / w**2], [s / w]], rtol=1e-11)


def models():
    """Every registered robot's model, and a 6-DoF arm to exercise multi-joint coupling."""
    return [robot(name).model for name in ROBOTS.names()] + [pin.buildSampleModelManipulator()]


@pytest.mark.parametrize("at", ["equilibrium", "elsewhere"])
@pytest.mark.parametrize("model", models(), ids=lambda m: m.name)
def test_ab_equal_central_finite_differences_of_aba(model, at):
    rng = np.random.default_rng(0)
    eq = equilibrium(model)
    q, v, tau = eq.q, eq.v, eq.tau
    if at == "elsewhere":
        q = pin.integrate(model, q, 0.3 * rng.standard_normal(model.nv))
        v, tau = rng.standard_normal(model.nv), rng.standard_normal(model.nv)
    lin = linearize(model, q, v, tau) if at == "elsewhere" else linearize(model)
    A, B = finite_difference_ab(model, q, v, tau)
    scale = max(1.0, np.abs(A).max())
    np.testing.assert_allclose(lin.A, A, atol=1e-6 * scale)
    np.testing.assert_allclose(lin.B, B, atol=1e-6 * max(1.0, np.abs(B).max()))


def test_every_robot_linearises_at_its_equilibrium(robot_name):
    r = robot(robot_name)
    if not r.linearizable:  # contacts: refused in one line, not linearised wrongly
        with pytest.raises(ValueError, match=f"robot '{robot_name}' is not linearisable"):
            linearize(r, dt=0.01)
        return
    lin = linearize(r, dt=0.01)
    n, nv, nu = r.model.nq + r.model.nv, r.model.nv, r.nu
    assert lin.A.shape == (n, n) and lin.B.shape == (n, nu)
    assert lin.Ad.shape == (n, n) and lin.Bd.shape == (n, nu)
    np.testing.assert_array_equal(lin.A[: r.model.nq, r.model.nq :], np.eye(nv))
    tau = r.actuation().T @ lin.tau_eq  # τ = Sᵀu_eq
    acc = pin.aba(r.model, r.model.createData(), lin.q_eq, lin.v_eq, tau)
    np.testing.assert_allclose(acc, 0.0, atol=1e-9)  # u_eq holds the equilibrium
    _, b_full = finite_difference_ab(r.model, lin.q_eq, lin.v_eq, tau)
    np.testing.assert_allclose(lin.B, b_full @ r.actuation().T, atol=1e-6 * np.abs(b_full).max())


@pytest.mark.parametrize("model", models(), ids=lambda m: m.name)
def test_discrete_model_matches_fine_simulation_of_the_linear_system(model):
    dt = 0.01
    lin = linearize(model, dt=dt)
    rng = np.random.default_rng(1)
    x0, u = rng.standard_normal(len(lin.A)), rng.standard_normal(lin.B.shape[1])
    reference = rk4_linear(lin.A, lin.B, x0, u, dt, n=1000)
    np.testing.assert_allclose(lin.Ad @ x0 + lin.Bd @ u, reference, rtol=1e-10, atol=1e-12)


def test_discrete_model_predicts_the_env_step_to_second_order(robot_name):
    """The nonlinear Pinocchio step from x_eq + εd differs from Ad εd + Bd εe by O(ε²) or less.

    Fine RK4 sub-steps make the integrator's own error (linear in ε) negligible; the pendulum's
    remainder is O(ε³) (sin x has no quadratic term).
    """
    r = robot(robot_name)
    if not r.linearizable:
        pytest.skip(f"{robot_name} is not linearisable (contacts): refused, tested above")
    env = PinocchioEnv(r, batch_size=1, dt=0.01, substeps=20)
    lin = linearize(r, dt=env.dt)
    nq = r.model.nq
    rng = np.random.default_rng(2)
    d, e = rng.standard_normal(len(lin.A)), rng.standard_normal(lin.B.shape[1])
    errors = []
    for eps in (1e-2, 5e-3):
        x = lin.x_eq + eps * d
        tau = torch.from_numpy(lin.tau_eq + eps * e)[None]
        q, v, *_ = env.transition(
            torch.from_numpy(x[:nq])[None], torch.from_numpy(x[nq:])[None], tau
        )
        x_next = torch.cat((q, v), -1)[0].numpy()
        errors.append(np.abs(x_next - lin.x_eq - (lin.Ad @ (eps * d) + lin.Bd @ (eps * e))).max())
    assert math.log2(errors[0] / errors[1]) > 1.8


def test_robot_equilibrium_method_is_used_with_gravity_compensation():
    class Tilted:
        model = robot().model

        def equilibrium(self):
            return torch.tensor([0.1], dtype=torch.float64), torch.zeros(1, dtype=torch.float64)

    eq = equilibrium(Tilted())
    np.testing.assert_allclose(eq.q, [0.1])
    np.testing.assert_allclose(eq.tau, [-G * math.sin(0.1)], rtol=1e-12)  # holds m l² ẍ = 0
    lin = linearize(Tilted())
    np.testing.assert_allclose(lin.A[1, 0], G * math.cos(0.1), rtol=1e-12)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="dt="):
        linearize(robot(), dt=-0.01)
    with pytest.raises(ValueError, match="q_eq has 2 entries; allowed: 1"):
        linearize(robot(), q_eq=[0.0, 0.0])
    lin = linearize(pin.buildSampleModelHumanoid())  # a free-flyer: nq = 35, nv = 34
    assert lin.A.shape == (68, 68) and lin.B.shape == (68, 34)  # in the tangent space


def test_zero_order_hold_of_an_integrator():
    """ẋ = u: Ad = 1, Bd = dt."""
    ad, bd = zero_order_hold(np.zeros((1, 1)), np.ones((1, 1)), 0.25)
    assert ad.item() == pytest.approx(1.0, abs=1e-15) and bd.item() == pytest.approx(
        0.25, abs=1e-15
    )


def test_pinrl_linearize_prints_and_writes_json(tmp_path, capsys):
    path = tmp_path / "lin.json"
    main(["robot=pendulum", "--json", str(path)])
    out = capsys.readouterr().out
    assert "eigenvalues of A:  3.13209, -3.13209" in out and "unstable" in out
    data = json.loads(path.read_text())
    np.testing.assert_allclose(data["A"], [[0.0, 1.0], [G, 0.0]], atol=1e-12)
    assert data["dt"] == 0.01 and data["robot"] == "pendulum"
    np.testing.assert_allclose(data["eigenvalues"]["real"], [math.sqrt(G), -math.sqrt(G)])


@pytest.mark.parametrize(
    "argv,expected",
    [
        (["robot=unicycle"], "robot='unicycle' is unknown; available: "),
        (["--frobnicate"], "unrecognized arguments: --frobnicate"),
        (["experiment=lqr_pendulum", "learner.r_weight=0"], "learner.r_weight=0.0 is invalid"),
    ],
)
def test_pinrl_linearize_refuses_bad_input_in_one_line(argv, expected, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"pinrl-linearize: error: {expected}") and err.count("\n") == 1

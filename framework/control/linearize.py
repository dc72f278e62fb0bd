"""Linearisation at the robot's equilibrium: ẋ ≈ A δx + B δu, and its zero-order hold over dt.

x = (q, v), u the actuator commands (τ = Sᵀu, S the robot's selection of its actuated dofs),
δx = x − x_eq, δu = u − u_eq. From Pinocchio's analytic ABA derivatives (Carpentier & Mansard,
RSS 2018), at (q_eq, v_eq, τ_eq = Sᵀu_eq):

    A = [[0, I], [∂ABA/∂q, ∂ABA/∂v]],   B = [[0], M(q_eq)⁻¹ Sᵀ].

The env holds τ over each control period (zero-order hold), so the exact discrete model of the
linear system is Ad = e^{A dt}, Bd = ∫₀^dt e^{As} ds B, read off one exponential of the augmented
matrix [[A, B], [0, 0]]·dt (Van Loan, IEEE TAC 1978). This replaces MapleSim's linearisation
of the seed paper's Modelica model.

Where nq ≠ nv (continuous joints, free-flyers) the linearisation is in the tangent space: δx =
(q ⊖ q_eq, v − v_eq) [2 nv] (:func:`state_offset`), and A, B have 2 nv rows; ABA's derivatives
are already taken in that space.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import torch

from framework.configuration import ConfigurationSpace


@dataclass
class Equilibrium:
    """A state (q, v) and the actuator command u [nu] that keeps it: ABA(q, v, Sᵀu) = 0."""

    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    """u_eq [nu] (the joint torques when every joint is actuated)."""


@dataclass
class Linearization:
    """ẋ ≈ A δx + B δu at an equilibrium; (Ad, Bd) its zero-order hold over ``dt`` (or None)."""

    q_eq: np.ndarray
    v_eq: np.ndarray
    tau_eq: np.ndarray
    """u_eq [nu], the actuator command at the equilibrium."""
    A: np.ndarray
    B: np.ndarray
    dt: float | None = None
    Ad: np.ndarray | None = None
    Bd: np.ndarray | None = None

    @property
    def x_eq(self) -> np.ndarray:
        """The equilibrium state (q_eq, v_eq) [nq + nv]."""
        return np.concatenate((self.q_eq, self.v_eq))

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A, sorted by decreasing real part; Re > 0 is an unstable mode."""
        return _sorted(np.linalg.eigvals(self.A), key=np.real)

    def discrete_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of Ad (= e^{λ dt}), sorted by decreasing modulus; |z| > 1 is unstable."""
        if self.Ad is None:
            raise ValueError("this linearisation has no dt, so no discrete model")
        return _sorted(np.linalg.eigvals(self.Ad), key=np.abs)

    def to_dict(self) -> dict:
        """Plain lists and numbers (JSON); eigenvalues as {"real": […], "imag": […]}."""
        d = {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}
        d["eigenvalues"] = _complex_json(self.eigenvalues())
        if self.Ad is not None:
            d["discrete_eigenvalues"] = _complex_json(self.discrete_eigenvalues())
        return d


def _sorted(values: np.ndarray, key) -> np.ndarray:
    return values[np.argsort(-key(values), kind="stable")]


def _plain(value):
    return value.tolist() if isinstance(value, np.ndarray) else value


def _complex_json(values: np.ndarray) -> dict:
    return {"real": values.real.tolist(), "imag": values.imag.tolist()}


def _model(robot) -> pin.Model:
    """The Pinocchio model of a robot plugin, or the model itself."""
    return getattr(robot, "model", robot)


def state_offset(space: ConfigurationSpace, x, x_eq) -> torch.Tensor:
    """δx = (q ⊖ q_eq, v − v_eq) [..., 2 nv] of states x [..., nq + nv] (x − x_eq when q is in
    a vector space): what a linear law u = u_eq − K δx acts on. x_eq is [nq + nv] or one per
    state [..., nq + nv] (a commanded set point)."""
    x = torch.as_tensor(x, dtype=torch.float64)
    x_eq = torch.as_tensor(x_eq, dtype=torch.float64)
    if space.vector_space:
        return x - x_eq
    nq = space.nq
    flat = x.reshape(-1, x.shape[-1]).numpy()
    eq = np.broadcast_to(x_eq.numpy(), x.shape).reshape(-1, x.shape[-1])
    dq = space.difference(eq[:, :nq], flat[:, :nq])
    dv = flat[:, nq:] - eq[:, nq:]
    return torch.from_numpy(np.concatenate((dq, dv), -1)).reshape(*x.shape[:-1], -1)


def _vector(value, n: int, name: str) -> np.ndarray:
    """``value`` (tensor, array or list) as a float64 vector of length n."""
    if isinstance(value, torch.Tensor):
        value = value.detach().cpu().numpy()
    out = np.asarray(value, dtype=np.float64).reshape(-1).copy()
    if out.shape != (n,):
        raise ValueError(f"{name} has {out.size} entries; allowed: {n}")
    return out


def actuation(robot) -> np.ndarray:
    """S [nu, nv] of a robot plugin (:meth:`framework.robot.Robot.actuation`); I for a model
    (or an object with a ``model`` and no actuation: every joint actuated)."""
    select = getattr(robot, "actuation", None)
    return np.eye(_model(robot).nv) if select is None else select()


def actuator_command(robot, tau: np.ndarray, what: str = "the equilibrium") -> np.ndarray:
    """u [nu] with Sᵀu = τ [nv]; ValueError if τ needs torque on a passive joint."""
    s = actuation(robot)
    u = s @ tau
    passive = tau - s.T @ u
    scale = max(1.0, float(np.abs(tau).max(initial=0.0)))
    if np.abs(passive).max(initial=0.0) > 1e-9 * scale:
        from framework.robot import dof_names

        names = dof_names(_model(robot))[np.abs(passive) > 1e-9 * scale].tolist()
        raise ValueError(
            f"{what} needs torque on the passive joint(s) {', '.join(names)}; allowed: a state "
            "the actuated joints alone can hold"
        )
    return u


def gravity_compensation(model: pin.Model, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """τ = RNEA(q, v, 0) = C(q, v)v + g(q): the torque giving zero acceleration at (q, v)."""
    data = model.createData()
    return pin.rnea(model, data, q, v, np.zeros(model.nv)).copy()


def equilibrium(robot) -> Equilibrium:
    """Where to linearise: ``robot.equilibrium()`` (:meth:`framework.robot.Robot.equilibrium`).

    It returns (q, v) or (q, v, u) (tensors, arrays or lists; u [nu], the actuator command).
    For a bare model and by default, q = pin.neutral (all zeros for revolute joints: the
    pendulum's upright x = 0) and v = 0; u defaults to gravity compensation, S·RNEA(q, v, 0)
    (0 for the upright pendulum), which must need no torque on a passive joint.
    """
    model = _model(robot)
    if isinstance(robot, pin.Model):
        q, v, tau = pin.neutral(model), np.zeros(model.nv), []
    else:
        q, v, *tau = robot.equilibrium()
    q, v = _vector(q, model.nq, "equilibrium q"), _vector(v, model.nv, "equilibrium v")
    nu = actuation(robot).shape[0]
    if tau:
        u = _vector(tau[0], nu, "equilibrium u")
    else:
        u = actuator_command(robot, gravity_compensation(model, q, v))
    return Equilibrium(q, v, u)


def zero_order_hold(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd) = (e^{A dt}, ∫₀^dt e^{As} ds B): exp([[A, B], [0, 0]]·dt) = [[Ad, Bd], [0, I]]."""
    n, m = B.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = A, B
    e = torch.linalg.matrix_exp(torch.from_numpy(aug * dt)).numpy()
    return e[:n, :n].copy(), e[:n, n:].copy()


def linearize(robot, q_eq=None, v_eq=None, tau_eq=None, dt: float | None = None) -> Linearization:
    """(A, B) of ẋ = f(x, u) at (q_eq, v_eq, τ_eq) from ABA derivatives; (Ad, Bd) if dt is given.

    ``robot`` is a robot plugin or a bare ``pin.Model``. Unset q_eq/v_eq come from
    :func:`equilibrium`; an unset τ_eq (the command u_eq [nu]) is the equilibrium's, or the one
    of RNEA(q_eq, v_eq, 0) when q_eq or v_eq is given. Torque limits are not part of the model
    (the env clips u, this does not).
    """
    model = _model(robot)
    if not getattr(robot, "linearizable", True):
        raise ValueError(
            f"robot {robot.cfg.name!r} is not linearisable: its stepper adds contacts the model "
            "alone does not have; allowed: a robot whose ABA describes it"
        )
    nq, nv = model.nq, model.nv
    s = actuation(robot)
    eq = equilibrium(robot)
    q = eq.q if q_eq is None else _vector(q_eq, nq, "q_eq")
    v = eq.v if v_eq is None else _vector(v_eq, nv, "v_eq")
    if tau_eq is not None:
        u = _vector(tau_eq, s.shape[0], "tau_eq")
    elif q_eq is None and v_eq is None:
        u = eq.tau
    else:
        u = actuator_command(robot, gravity_compensation(model, q, v), "(q_eq, v_eq)")
    data = model.createData()  # the returned arrays are views into data: keep it alive
    ddq_dq, ddq_dv, minv = pin.computeABADerivatives(model, data, q, v, s.T @ u)
    A = np.zeros((2 * nv, 2 * nv))  # in the tangent space: δx = (q ⊖ q_eq, v − v_eq)
    A[:nv, nv:] = np.eye(nv)  # (q ⊖ q_eq)˙ = v
    A[nv:, :nv], A[nv:, nv:] = ddq_dq, ddq_dv  # v̇ = ABA(q, v, τ)
    B = np.zeros((2 * nv, s.shape[0]))
    B[nv:] = minv @ s.T  # ∂ABA/∂u = M(q)⁻¹ Sᵀ
    lin = Linearization(q, v, u, A + 0.0, B + 0.0)  # + 0.0: no -0.0 in the output
    if dt is not None:
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt={dt!r} is invalid; allowed: a finite number of seconds > 0")
        lin.dt = float(dt)
        lin.Ad, lin.Bd = zero_order_hold(A, B, lin.dt)
    return lin

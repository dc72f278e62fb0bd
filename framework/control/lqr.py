"""Riccati equations and the LQR gain: the model-based reference every learned controller is
measured against (framework/control/evaluation.py) and the ``lqr`` learner's gain.

K minimises Σ_k δx_kᵀQδx_k + δu_kᵀRδu_k on the zero-order-hold model (Ad, Bd) of
framework/control/linearize.py (discrete Riccati equation), or ∫ δxᵀQδx + δuᵀRδu dt on (A, B)
(continuous one). Both are solved in numpy (no scipy): the discrete one by the
structure-preserving doubling algorithm (Chu, Fan & Lin 2005), the continuous one by the
matrix sign function of the Hamiltonian (Roberts 1971; Byers 1987); both are checked by
their residual.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from framework.configuration import ConfigurationSpace
from framework.control.linearize import Linearization, linearize, state_offset


class RiccatiError(ValueError):
    """The Riccati equation has no stabilising solution for these (A, B, Q, R)."""

    def __init__(self, what: str):
        self.what = what
        super().__init__(
            f"the {what} Riccati equation has no stabilising solution: is (A, B) stabilisable "
            "and (A, Q) detectable?"
        )


def _check(p: np.ndarray, residual: np.ndarray, closed_loop: np.ndarray, what: str) -> None:
    """Refuse a P that is not finite, leaves a residual, or does not stabilise the loop."""
    scale = max(1.0, float(np.abs(p).max()))
    if not (np.all(np.isfinite(p)) and float(np.abs(residual).max()) <= 1e-8 * scale):
        raise RiccatiError(what)
    eig = np.linalg.eigvals(closed_loop)
    if (np.abs(eig).max() >= 1.0) if what == "discrete" else (eig.real.max() >= 0.0):
        raise RiccatiError(what)


def solve_dare(A, B, Q, R, tol: float = 1e-14, max_iter: int = 100) -> np.ndarray:
    """P = AᵀPA − AᵀPB(R + BᵀPB)⁻¹BᵀPA + Q by structure-preserving doubling (quadratic rate)."""
    eye = np.eye(A.shape[0])
    a, g, h = A.copy(), B @ np.linalg.solve(R, B.T), Q.copy()
    with np.errstate(over="ignore", invalid="ignore"):  # a divergence is refused by _check
        for _ in range(max_iter):
            w = eye + g @ h
            w_a, w_g = np.linalg.solve(w, a), np.linalg.solve(w, g)
            a, g, h_next = a @ w_a, g + a @ w_g @ a.T, h + a.T @ h @ w_a
            done = np.abs(h_next - h).max() <= tol * max(1.0, np.abs(h_next).max())
            h = h_next
            if done or not np.all(np.isfinite(h)):
                break
        p = 0.5 * (h + h.T)
        if not np.all(np.isfinite(p)):
            raise RiccatiError("discrete")
        bp = B.T @ p
        k = np.linalg.solve(R + bp @ B, bp @ A)
        _check(p, A.T @ p @ A - p - A.T @ p @ B @ k + Q, A - B @ k, "discrete")
    return p


def solve_care(A, B, Q, R, tol: float = 1e-13, max_iter: int = 100) -> np.ndarray:
    """P of AᵀP + PA − PBR⁻¹BᵀP + Q = 0 from W = sign([[A, −G], [−Q, −Aᵀ]]), G = BR⁻¹Bᵀ.

    [I; P] spans the stable invariant subspace of the Hamiltonian, where W = −I, so
    [W12; W22 + I] P = −[W11 + I; W21] (least squares).
    """
    n, eye = A.shape[0], np.eye(A.shape[0])
    g = B @ np.linalg.solve(R, B.T)
    z = np.block([[A, -g], [-Q, -A.T]])
    try:
        for _ in range(max_iter):
            c = abs(np.linalg.det(z)) ** (-1.0 / (2 * n))  # determinant scaling: fewer steps
            z_next = 0.5 * (c * z + np.linalg.inv(z) / c)
            done = np.abs(z_next - z).max() <= tol * np.abs(z_next).max()
            z = z_next
            if done:
                break
    except (np.linalg.LinAlgError, ZeroDivisionError):  # an eigenvalue on the imaginary axis
        raise RiccatiError("continuous") from None
    w11, w12, w21, w22 = z[:n, :n], z[:n, n:], z[n:, :n], z[n:, n:]
    p = np.linalg.lstsq(np.vstack((w12, w22 + eye)), -np.vstack((w11 + eye, w21)), rcond=None)[0]
    p = 0.5 * (p + p.T)
    _check(p, A.T @ p + p @ A - p @ g @ p + Q, A - g @ p, "continuous")
    return p


def lqr_gain(
    lin: Linearization, Q: np.ndarray, R: np.ndarray, discrete: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """(K, P): K = (R + BdᵀPBd)⁻¹BdᵀPAd (discrete) or R⁻¹BᵀP (continuous)."""
    if discrete:
        if lin.Ad is None:
            raise ValueError("a discrete LQR gain needs the linearisation's dt")
        p = solve_dare(lin.Ad, lin.Bd, Q, R)
        k = np.linalg.solve(R + lin.Bd.T @ p @ lin.Bd, lin.Bd.T @ p @ lin.Ad)
    else:
        p = solve_care(lin.A, lin.B, Q, R)
        k = np.linalg.solve(R, lin.B.T @ p)
    return k, p


def design_target(robot) -> tuple[object, np.ndarray | None]:
    """(the robot an LQR is designed on, the state indices its gain acts on or None): the robot
    itself, or the :meth:`~framework.robot.Robot.linear_surrogate` of one that is not
    linearisable (ValueError if it has none)."""
    if robot.linearizable:
        return robot, None
    surrogate = robot.linear_surrogate()
    if surrogate is None:
        return robot, None  # linearize() says why it refuses
    target, index = surrogate
    return target, np.asarray(index, dtype=np.int64)


def uncontrollable_modes(lin: Linearization, names: list[str]) -> list[str]:
    """The modes of A no input reaches that do not decay, each as "λ along <its largest state
    entries>": by the PBH test, a left null vector w of [A − λI, B] (wᴴ(A − λI) = 0, wᴴB = 0)
    at an eigenvalue λ with Re λ ≥ 0 (from the SVD, so a repeated λ's Jordan block is covered)."""
    a, b = lin.A, lin.B
    n = a.shape[0]
    scale = max(1.0, float(np.abs(a).max()), float(np.abs(b).max()))
    found: dict[str, complex] = {}
    lams = np.linalg.eigvals(a)
    for lam in np.unique(np.round(lams[lams.real >= -1e-9], 3)):  # a Jordan block's rounding
        u, sv, _ = np.linalg.svd(np.hstack([a - lam * np.eye(n), b]))
        for w in u[:, sv <= 1e-6 * scale].T:
            w = np.abs(w) / np.abs(w).max()
            found.setdefault(", ".join(names[k] for k in np.nonzero(w >= 0.5)[0]), lam)
    return [f"λ = {lam.real:.3g} along {entries}" for entries, lam in found.items()]


def embed_gain(k: np.ndarray, index: np.ndarray, nx: int) -> np.ndarray:
    """The gain [nu, nx] acting only on the entries ``index`` of the tangent state δx [nx]
    (K on them, 0 elsewhere)."""
    full = np.zeros((k.shape[0], nx))
    full[:, index] = k
    return full


def lqr_law(robot, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K, x_eq, u_eq) of the discrete LQR (Q = I, R = I, or the robot's
    :meth:`~framework.robot.Robot.lqr_weights`) of ``robot`` at the control period
    ``dt``, for u = u_eq − K(x − x_eq); raises ValueError saying why there is none (the robot
    cannot be linearised, observes something other than x = (q, v), or has no stabilising gain).
    A robot with a linear surrogate gets the surrogate's gain on the surrogate's entries.
    """
    target, index = design_target(robot)
    try:
        lin = linearize(target, dt=dt)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise ValueError(f"it cannot be linearised ({exc})") from None
    q = torch.as_tensor(lin.q_eq)[None] + 0.1
    v = torch.as_tensor(lin.v_eq)[None] - 0.2
    if not torch.equal(target.observation(q, v), torch.cat((q, v), dim=-1)):
        raise ValueError("its observation is not x = (q, v), on which the gain acts")
    nx, nu = lin.B.shape
    try:
        weights = target.lqr_weights() or (np.eye(nx), np.eye(nu))
        k, _ = lqr_gain(lin, *weights, discrete=True)
    except (RiccatiError, np.linalg.LinAlgError) as exc:
        modes = uncontrollable_modes(lin, target.offset_names())
        if modes:
            raise ValueError(f"no actuator reaches its modes {'; '.join(modes)}") from None
        raise ValueError(f"it has no stabilising LQR gain ({exc})") from None
    if index is None:
        return k, lin.x_eq, lin.tau_eq.copy()
    q_eq, v_eq, u_eq = robot.equilibrium()
    x_eq = np.concatenate((np.asarray(q_eq, float), np.asarray(v_eq, float)))
    return embed_gain(k, index, 2 * robot.model.nv), x_eq, np.asarray(u_eq, float).copy()


def commanded(robot, obs: torch.Tensor, x_eq: torch.Tensor, u_eq: torch.Tensor):
    """(x, x_eq, u_eq) a law u = u_eq − K(x ⊖ x_eq) acts on, for observations obs [..., d]:
    obs itself and the fixed set point, or, for a task with commands (framework/commands.py),
    obs less its last k entries (the command c) and each row's set point under its c
    (:meth:`~framework.robot.Robot.set_points`)."""
    box = None if robot is None else robot.command_box()
    if box is None:
        return obs, x_eq, u_eq
    k = len(box[0])
    x, c = obs[..., :-k], obs[..., -k:]
    xs, us = robot.set_points(c.reshape(-1, k))
    return x, xs.reshape(x.shape), us.reshape(*x.shape[:-1], -1)


def lqr_controller(robot, dt: float) -> Callable[[torch.Tensor], torch.Tensor] | None:
    """The reference controller u = u_eq − K(x − x_eq) of :func:`lqr_law`, clipped to the
    effort limit; None if the robot has none. obs [..., nq + nv] (then a task's command c) →
    command u [..., nu]."""
    try:
        k, x_eq, u_eq = lqr_law(robot, dt)
    except ValueError:
        return None
    gain, x_eq, u_eq = torch.from_numpy(k), torch.from_numpy(x_eq), torch.from_numpy(u_eq)
    limit = torch.as_tensor(robot.effort_bound())
    space = ConfigurationSpace(robot.model)

    def controller(obs: torch.Tensor) -> torch.Tensor:
        """u = u_eq − K δx (δx = x − x_eq in a vector space), within ±effort limit."""
        x, x_set, u_set = commanded(robot, obs, x_eq, u_eq)
        u = u_set - state_offset(space, x, x_set) @ gain.T
        return torch.maximum(torch.minimum(u, limit), -limit)

    controller.gain = k  # type: ignore[attr-defined]
    return controller

"""Linear-quadratic regulator at the robot's equilibrium: a model-based baseline, learning nothing.

u = u_eq − K (x − x_eq), K minimising Σ_k δx_kᵀQδx_k + δu_kᵀRδu_k on the zero-order-hold model
(Ad, Bd) of framework/linearize.py (discrete Riccati equation), or ∫ δxᵀQδx + δuᵀRδu dt on (A, B)
(continuous one). The Riccati equations are solved in numpy (no scipy): the discrete one by the
structure-preserving doubling algorithm (Chu, Fan & Lin 2005), the continuous one by the matrix
sign function of the Hamiltonian (Roberts 1971; Byers 1987); both are checked by their residual.

The gain needs the robot's model, which :class:`~framework.learner.EnvInfo` does not carry:
:meth:`LQR.bind` takes the env (``env.robot``, ``env.dt``) and linearises it;
:meth:`LQR.set_linear_model` takes any :class:`~framework.linearize.Linearization`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDictBase

from framework.errors import ConfigError
from framework.learner import LEARNERS, EnvInfo, Learner, LearnerConfig
from framework.linearize import Linearization, linearize


@dataclass
class LQRConfig(LearnerConfig):
    """Weights of the quadratic cost of the LQR baseline."""

    name: str = "lqr"
    q_weights: list[float] | None = None
    """Diagonal of Q, one weight ≥ 0 per state entry (q, then v); null: Q = I."""
    r_weight: float = 1.0
    """R = r_weight·I on the torques (> 0)."""
    discrete: bool = True
    """Gain of the discrete Riccati equation on the zero-order hold at the control period
    (exact for the sampled loop); false: of the continuous one, applied every period."""

    def validate(self, obs_dim: int | None = None) -> None:
        """Refuse weights that do not define a positive (semi-)definite cost."""
        if self.q_weights is not None:
            w = list(self.q_weights)
            if obs_dim is not None and len(w) != obs_dim:
                raise ConfigError(
                    "learner.q_weights", w, f"a list of {obs_dim} numbers ≥ 0, or null"
                )
            if not all(math.isfinite(x) and x >= 0 for x in w):
                raise ConfigError("learner.q_weights", w, "finite numbers ≥ 0, or null")
        if not (math.isfinite(self.r_weight) and self.r_weight > 0):
            raise ConfigError("learner.r_weight", self.r_weight, "a finite number > 0")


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


@LEARNERS.register("lqr")
class LQR(Learner):
    """u = u_eq − K (x − x_eq), clipped to the torque bound; the same K for every member.

    Writes ``state_value`` = −δxᵀPδx, the negative cost-to-go of the linear model (≤ 0, in the
    units of the LQR cost, not comparable with the RL learners' V̂ ∈ [0, V_max]); ``noise`` and
    ``noise_std`` are zeros, and :meth:`update` writes ``td_error`` = 0 (nothing is learned).
    The observation must be (q, v) (the robot's default).
    """

    config_class = LQRConfig

    def __init__(self, cfg: LQRConfig, env: EnvInfo):
        super().__init__(cfg, env)
        cfg.validate(env.obs_dim)
        self.linear_model: Linearization | None = None
        # derived from the model and cfg alone, so not saved in checkpoints
        for name in ("gain", "cost_to_go", "x_eq", "u_eq"):
            self.register_buffer(name, None, persistent=False)

    def bind(self, env) -> LQR:
        """Linearise ``env.robot`` at its equilibrium with the zero-order hold of ``env.dt``."""
        robot = env.robot
        lin = linearize(robot, dt=env.dt)
        q = torch.as_tensor(lin.q_eq)[None] + 0.1
        v = torch.as_tensor(lin.v_eq)[None] - 0.2
        if not torch.equal(robot.observation(q, v), torch.cat((q, v), dim=-1)):
            raise ValueError(
                f"learner=lqr needs the observation x = (q, v); robot {robot.cfg.name!r} "
                "observes something else"
            )
        return self.set_linear_model(lin)

    def set_linear_model(self, lin: Linearization) -> LQR:
        """Use ``lin`` (A, B, Ad, Bd, x_eq, u_eq) and compute the gain K and cost-to-go P."""
        cfg, info = self.cfg, self.env_info
        nx, nu = lin.B.shape
        if (nx, nu) != (info.obs_dim, info.action_dim):
            raise ValueError(
                f"linear model has {nx} states and {nu} inputs; the env: {info.obs_dim} and "
                f"{info.action_dim}"
            )
        weights = np.ones(nx) if cfg.q_weights is None else np.asarray(cfg.q_weights, float)
        try:
            k, p = lqr_gain(lin, np.diag(weights), cfg.r_weight * np.eye(nu), cfg.discrete)
        except RiccatiError as exc:
            allowed = f"weights with (A, Q) detectable (no stabilising {exc.what} LQR gain)"
            raise ConfigError("learner.q_weights", cfg.q_weights, allowed) from exc
        u_max = info.action_max.numpy()
        if np.any(np.abs(lin.tau_eq) > u_max):
            warnings.warn(
                f"the equilibrium torque {lin.tau_eq} exceeds the torque bound {u_max}: "
                "the clipped LQR cannot hold it",
                stacklevel=2,
            )
        self.linear_model = lin
        self.gain, self.cost_to_go = torch.from_numpy(k), torch.from_numpy(p)
        self.x_eq, self.u_eq = torch.from_numpy(lin.x_eq), torch.from_numpy(lin.tau_eq.copy())
        return self

    def closed_loop_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the sampled loop Ad − BdK (|z| < 1 is stable), by decreasing modulus.

        Without a dt, those of the continuous loop A − BK (Re < 0 is stable).
        """
        lin, k = self._model(), self.gain.numpy()
        z = np.linalg.eigvals(lin.A - lin.B @ k if lin.Ad is None else lin.Ad - lin.Bd @ k)
        return z[np.argsort(-np.abs(z) if lin.Ad is not None else -z.real, kind="stable")]

    def _model(self) -> Linearization:
        if self.linear_model is None:
            raise RuntimeError("learner=lqr has no linear model: call learner.bind(env) first")
        return self.linear_model

    def policy(self, obs: torch.Tensor) -> torch.Tensor:
        """u = u_eq − K (x − x_eq), clipped to ±action_max."""
        self._model()
        u = self.u_eq - (obs - self.x_eq) @ self.gain.T
        return torch.clamp(u, -self.env_info.action_max, self.env_info.action_max)

    def act(self, td: TensorDictBase) -> TensorDictBase:
        """u = u_eq − K (x − x_eq), clipped to ±action_max; V = −δxᵀPδx."""
        u = self.policy(td["observation"])
        dx = td["observation"] - self.x_eq
        value = -((dx @ self.cost_to_go) * dx).sum(-1)
        zeros = torch.zeros_like(value)
        td.update({"action": u, "state_value": value, "noise": torch.zeros_like(u),
                   "noise_std": zeros})  # fmt: skip
        return td

    def update(self, td: TensorDictBase) -> TensorDictBase:
        """Nothing to learn: ``td_error`` = 0."""
        td.set("td_error", torch.zeros(td.batch_size, dtype=torch.float64))
        return td

"""Linear-quadratic regulator at the robot's equilibrium: a model-based baseline, learning nothing.

u = u_eq − K (x − x_eq), K from the Riccati equations of framework/control/lqr.py (discrete on the
zero-order hold at env.dt, or continuous) with the config's weights Q and R.

The gain needs the robot's model, which :class:`~framework.learner.EnvInfo` does not carry:
:meth:`LQR.bind` takes the env (``env.robot``, ``env.dt``) and linearises it;
:meth:`LQR.set_linear_model` takes any :class:`~framework.control.linearize.Linearization`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDictBase

from framework.configuration import ConfigurationSpace
from framework.control.linearize import Linearization, linearize, state_offset
from framework.control.lqr import (
    RiccatiError,
    commanded,
    design_target,
    embed_gain,
    lqr_gain,
    solve_care,
    solve_dare,
    uncontrollable_modes,
)
from framework.control.softened import (
    check_positive,
    clipped,
    correction_bound,
    softened_gain,
)
from framework.errors import ConfigError
from framework.learner import LEARNERS, EnvInfo, Learner, LearnerConfig

__all__ = ["LQR", "LQRConfig", "RiccatiError", "lqr_gain", "solve_care", "solve_dare"]


@dataclass
class LQRConfig(LearnerConfig):
    """Weights of the quadratic cost of the LQR baseline."""

    name: str = "lqr"
    q_weights: list[float] | None = None
    """Diagonal of Q, one weight ≥ 0 per entry of the state's tangent space (δq [nv], then
    v [nv]: the entries of (q, v) when nq = nv, 2·nv of them); null: Q = I, or the robot's
    own Q and R (``Robot.lqr_weights``, e.g. robot=urdf's Bryson rule)."""
    r_weight: float = 1.0
    """R = r_weight·I on the torques (> 0), or r_weight times the robot's own R."""
    discrete: bool = True
    """Gain of the discrete Riccati equation on the zero-order hold at the control period
    (exact for the sampled loop); false: of the continuous one, applied every period."""
    gain_scale: list[float] | None = None
    """g, one per actuator (> 0): the correction −K δx scaled to −diag(g) K δx, a softened LQR
    (framework/control/softened.py); null: g = 1. The printed gain is diag(g) K; the logged
    value stays the Riccati design's −δxᵀPδx."""
    correction_clip: list[float] | None = None
    """c, one per actuator (N·m, > 0): the correction clipped to ±c; null: not clipped."""

    def validate(self, n_x: int | None = None) -> None:
        """Refuse weights that do not define a positive (semi-)definite cost on ``n_x`` states."""
        if self.q_weights is not None:
            w = list(self.q_weights)
            if n_x is not None and len(w) != n_x:
                raise ConfigError("learner.q_weights", w, f"a list of {n_x} numbers ≥ 0, or null")
            if not all(math.isfinite(x) and x >= 0 for x in w):
                raise ConfigError("learner.q_weights", w, "finite numbers ≥ 0, or null")
        if not (math.isfinite(self.r_weight) and self.r_weight > 0):
            raise ConfigError("learner.r_weight", self.r_weight, "a finite number > 0")
        check_positive("learner.gain_scale", self.gain_scale)
        check_positive("learner.correction_clip", self.correction_clip)


@LEARNERS.register("lqr")
class LQR(Learner):
    """u = u_eq − K (x − x_eq), clipped to the torque bound; the same K for every member.

    Writes ``state_value`` = −δxᵀPδx, the negative cost-to-go of the linear model (≤ 0, in the
    units of the LQR cost, not comparable with the RL learners' V̂ ∈ [0, V_max]); ``noise`` and
    ``noise_std`` are zeros, and :meth:`update` writes ``td_error`` = 0 (nothing is learned).
    The observation must be (q, v) (the robot's default).
    """

    config_class = LQRConfig
    pools_envs = True  # one gain for every robot
    without_autograd = True  # learns nothing
    linear_feedback = True  # pinrl-linearize prints the gain and the closed loop

    def __init__(self, cfg: LQRConfig, env: EnvInfo):
        super().__init__(cfg, env)
        cfg.validate()  # the number of weights is checked against the model (bind)
        self.linear_model: Linearization | None = None
        self.space: ConfigurationSpace | None = None  # the robot's q manifold; set by bind()
        self.design_index: np.ndarray | None = None  # a contact robot's surrogate entries
        self.robot_weights = None  # the robot's (Q, R) (Robot.lqr_weights), set by bind()
        self.state_labels: list[str] | None = None
        self.actuated_joints: list[str] | None = None
        self.robot = None  # set by bind(): a task's commands move the set point
        self.bound: torch.Tensor | None = None  # c of a softened LQR (correction_clip)
        # derived from the model and cfg alone, so not saved in checkpoints
        for name in ("gain", "cost_to_go", "x_eq", "u_eq"):
            self.register_buffer(name, None, persistent=False)

    def bind(self, env) -> LQR:
        """Linearise ``env.robot`` at its equilibrium with the zero-order hold of ``env.dt``."""
        robot = self.robot = env.robot
        target, index = design_target(robot)  # a contact robot: its linear surrogate
        self.space = ConfigurationSpace(target.model)
        self.robot_weights = target.lqr_weights()
        self.state_labels = target.offset_names()  # (δq, δv), to name an uncontrollable mode
        self.actuated_joints = target.cfg.actuated_joints
        try:
            lin = linearize(target, dt=env.dt)
        except ValueError as exc:  # e.g. an equilibrium the actuated joints cannot hold
            raise ConfigError("learner", "lqr", f"a robot it can linearise: {exc}") from None
        q = torch.as_tensor(lin.q_eq)[None] + 0.1
        v = torch.as_tensor(lin.v_eq)[None] - 0.2
        if not torch.equal(target.observation(q, v), torch.cat((q, v), dim=-1)):
            raise ConfigError("learner", "lqr", f"another learner for robot.task="
                              f"{robot.cfg.task!r} (the LQR acts on x = (q, v), which it does "
                              "not observe; a swing-up's model-based controller is "
                              "learner=reference)")  # fmt: skip
        if index is None:
            return self.set_linear_model(lin)
        return self.set_linear_model(lin, index, robot)

    def set_linear_model(self, lin: Linearization, index=None, robot=None) -> LQR:
        """Use ``lin`` (A, B, Ad, Bd, x_eq, u_eq) and compute the gain K and cost-to-go P.

        With ``index`` (a contact robot's surrogate, :func:`~framework.control.lqr.design_target`),
        ``lin`` is the surrogate's: K and P act on the state entries ``index`` of ``robot``.
        """
        cfg, info = self.cfg, self.env_info
        nx, nu = lin.B.shape
        n_x = info.obs_dim if self.space is None else 2 * self.space.nv  # tangent states
        if index is not None:
            n_x = len(index)
        if (nx, nu) != (n_x, info.action_dim):
            raise ValueError(
                f"linear model has {nx} states and {nu} inputs; the env: {n_x} and "
                f"{info.action_dim}"
            )
        n_full = n_x if index is None else 2 * robot.model.nv
        cfg.validate(n_full)
        weights = np.ones(nx) if cfg.q_weights is None else np.asarray(cfg.q_weights, float)
        if index is not None and cfg.q_weights is not None:
            weights = weights[index]
        q_w, r_w = np.diag(weights), np.eye(nu)
        if cfg.q_weights is None and self.robot_weights is not None:  # the robot's own (Q, R)
            q_w, r_w = self.robot_weights
        try:
            k, p = lqr_gain(lin, q_w, cfg.r_weight * r_w, cfg.discrete)
        except RiccatiError as exc:
            names = self.state_labels if index is None else None
            modes = [] if names is None else uncontrollable_modes(lin, names)
            if modes:
                raise ConfigError("robot.actuated_joints", self.actuated_joints,
                                  f"joints that reach every mode ({'; '.join(modes)} is "
                                  "uncontrollable)") from exc  # fmt: skip
            allowed = f"weights with (A, Q) detectable (no stabilising {exc.what} LQR gain)"
            raise ConfigError("learner.q_weights", cfg.q_weights, allowed) from exc
        u_max = info.action_max.numpy()
        if np.any(np.abs(lin.tau_eq) > u_max):
            warnings.warn(
                f"the equilibrium torque {lin.tau_eq} exceeds the torque bound {u_max}: "
                "the clipped LQR cannot hold it",
                stacklevel=2,
            )
        self.linear_model, self.design_index = lin, index
        x_eq = lin.x_eq
        if index is not None:  # act on the surrogate's entries of the full tangent state
            q_eq, v_eq, _ = robot.equilibrium()
            x_eq = np.concatenate((np.asarray(q_eq, float), np.asarray(v_eq, float)))
            n = 2 * robot.model.nv
            k, full = embed_gain(k, index, n), np.zeros((n, n))
            full[np.ix_(index, index)] = p
            p = full
            self.space = ConfigurationSpace(robot.model)  # δx = (q ⊖ q_eq, v − v_eq)
        k = softened_gain(k, cfg.gain_scale, "learner.gain_scale")
        self.bound = correction_bound(cfg.correction_clip, nu, "learner.correction_clip")
        self.gain, self.cost_to_go = torch.from_numpy(k), torch.from_numpy(p)
        self.x_eq, self.u_eq = torch.from_numpy(x_eq), torch.from_numpy(lin.tau_eq.copy())
        return self

    def closed_loop_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the sampled loop Ad − BdK (|z| < 1 is stable), by decreasing modulus.

        Without a dt, those of the continuous loop A − BK (Re < 0 is stable).
        """
        lin, k = self._model(), self.gain.numpy()
        if self.design_index is not None:  # the surrogate's loop
            k = k[:, self.design_index]
        z = np.linalg.eigvals(lin.A - lin.B @ k if lin.Ad is None else lin.Ad - lin.Bd @ k)
        return z[np.argsort(-np.abs(z) if lin.Ad is not None else -z.real, kind="stable")]

    def _model(self) -> Linearization:
        if self.linear_model is None:
            raise RuntimeError("learner=lqr has no linear model: call learner.bind(env) first")
        return self.linear_model

    def policy(self, obs: torch.Tensor) -> torch.Tensor:
        """u = u_eq − K (x − x_eq) (its correction clipped to ±c where softened), clipped to
        ±action_max."""
        u_eq, correction = self.correction(obs)
        u = u_eq + clipped(correction, self.bound)
        return torch.clamp(u, -self.env_info.action_max, self.env_info.action_max)

    def correction(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(u_eq, −K δx) [..., nu] at ``obs``, before any clip (K: diag(g) K where scaled)."""
        self._model()
        x, x_eq, u_eq = commanded(self.robot, obs, self.x_eq, self.u_eq)
        return u_eq, -self._offset(x, x_eq) @ self.gain.T

    def _offset(self, x: torch.Tensor, x_eq: torch.Tensor) -> torch.Tensor:
        """δx = (q ⊖ q_eq, v − v_eq) (x − x_eq when q is in a vector space)."""
        if self.space is None:
            return x - x_eq
        return state_offset(self.space, x, x_eq)

    def act(self, td: TensorDictBase) -> TensorDictBase:
        """u = u_eq − K (x − x_eq), clipped to ±action_max; V = −δxᵀPδx."""
        u = self.policy(td["observation"])
        dx = self._offset(*commanded(self.robot, td["observation"], self.x_eq, self.u_eq)[:2])
        value = -((dx @ self.cost_to_go) * dx).sum(-1)
        zeros = torch.zeros_like(value)
        td.update({"action": u, "state_value": value, "noise": torch.zeros_like(u),
                   "noise_std": zeros})  # fmt: skip
        return td

    def update(self, td: TensorDictBase) -> TensorDictBase:
        """Nothing to learn: ``td_error`` = 0."""
        td.set("td_error", torch.zeros(td.batch_size, dtype=torch.float64))
        return td

"""The seed paper's learner: RBF critic by residual gradient, RBF noise-perturbed actor."""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass, field

import torch
from tensordict import TensorDictBase

from framework.errors import ConfigError
from framework.learner import LEARNERS, EnvInfo, Learner, LearnerConfig, trajectory_ends
from learners import rbf_fused
from learners.actors import actor_preactivation, actor_step, noise_std, perturbed_action
from learners.critics import (
    linear_value,
    max_value,
    residual_direction,
    residual_gradient_step,
    stable_lr_bound,
)
from learners.features import RBFConfig, RBFFeatures
from learners.noise import NoiseTable, OUNoise
from learners.rbf_policy import RBFPolicy
from learners.residual import LQROffset

FAILURE_VALUES = ("zero", "reinit", "next")
ACTION_OFFSETS = ("none", "lqr")
KERNELS = ("auto", "torch", "fused")


@dataclass
class RBFActorCriticConfig(LearnerConfig):
    """Parameters of the paper's actor-critic (sec. I and III)."""

    name: str = "rbf_actor_critic"
    gamma: float = 0.8
    """Discount factor γ, in (0, 1)."""
    critic_lr: float = 0.6
    """Critic learning rate η (eq. 9); stable for any normalized φ below 2/(1+γ)²."""
    actor_lr: float = 0.9
    """Actor learning rate η_A (eq. 10)."""
    u_max: float = 5.0
    """Torque scale u_max of the actor (eq. 11)."""
    sigma0: float = 0.53
    """Noise standard deviation constant σ0."""
    sigma_floor: float = 0.08
    """Lower clip of σ/σ0 (the paper's 0.08)."""
    rbf: RBFConfig = field(default_factory=RBFConfig)
    """Basis shared by critic and actor."""
    failure_value: str = "zero"
    """V̂(x') at a failure: zero (terminal), reinit (bootstrap through the re-initial state)
    or next (the failed state's own V̂, as if nothing happened)."""
    failure_penalty: float = 0.0
    """Subtracted from the reward on the failing step (0 = the paper's reward only)."""
    noise_hold_steps: int = 1
    """Control steps each noise sample n is held for (1 = a fresh sample every step)."""
    clip_action: bool = True
    """Clip u to ±u_max after adding the noise."""
    actor_tanh_gradient: bool = False
    """Actor step along ∂u/∂w_a = u_max(1 − tanh²A)φ instead of ∂A/∂w_a = φ (false = eq. 10)."""
    actor_trace: float = 0.0
    """λ_A: actor trace z ← γλ_A z + n ∂u/∂w_a, w_a ← w_a + η_A δ z, 0 at a failure or a
    truncation (0 = eq. 10)."""
    critic_trace: float = 0.0
    """λ of a critic trace z ← γλ z + (φ − γφ'), w ← w + η δ z, 0 at a failure or a
    truncation (0 = eq. 9)."""
    critic_lr_normalized: bool = False
    """Critic step η/‖φ − γφ'‖² (NLMS; stable for 0 < η < 2) instead of η (false = eq. 9)."""
    noise_time_constant: float = 0.0
    """τ (s) of Ornstein–Uhlenbeck noise n_k = a n_{k−1} + √(1−a²) ε_k, a = e^{−dt/τ}; 0 = white."""
    action_offset: str = "none"
    """none (eq. 11), or lqr: u = u_LQR(x) + u_max·tanh(A) + σn, residual learning on the
    robot's LQR (learners/residual.py): with zero weights the policy is the LQR."""
    kernel: str = "auto"
    """torch: the reference, eq. 9–11 in torch's operations (every switch, K robots per
    member); fused: one compiled pass per member and step (learners/rbf_fused.py, a C
    extension built at install; one robot per member), the same equations with its sums in
    another order, so not bit for bit torch's (the same statistics: tests/framework/
    test_paper_statistics.py); auto: fused where it is built and K = 1 (faster at every B,
    docs/results/speed.md), else torch. Each kernel is deterministic: member = solo, resume
    bit for bit."""

    def validate(self, obs_dim: int | None = None) -> None:
        """Refuse values outside the algorithm's domain; warn above the stability bound."""
        p = "learner"
        if not (0.0 < self.gamma < 1.0):
            raise ConfigError(f"{p}.gamma", self.gamma, "0 < gamma < 1")
        for name in ("critic_lr", "actor_lr", "u_max", "sigma0"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"{p}.{name}", value, "a finite number > 0")
        if not (0.0 <= self.sigma_floor <= 1.0):
            raise ConfigError(f"{p}.sigma_floor", self.sigma_floor, "0 ≤ sigma_floor ≤ 1")
        if self.failure_value not in FAILURE_VALUES:
            raise ConfigError(f"{p}.failure_value", self.failure_value, ", ".join(FAILURE_VALUES))
        if self.noise_hold_steps < 1:
            raise ConfigError(f"{p}.noise_hold_steps", self.noise_hold_steps, "an integer ≥ 1")
        for name in ("actor_trace", "critic_trace"):
            if not (0.0 <= getattr(self, name) <= 1.0):
                raise ConfigError(f"{p}.{name}", getattr(self, name), "0 ≤ lambda ≤ 1")
        if not (math.isfinite(self.noise_time_constant) and self.noise_time_constant >= 0):
            raise ConfigError(f"{p}.noise_time_constant", self.noise_time_constant, "τ ≥ 0 s")
        if self.noise_time_constant and self.noise_hold_steps != 1:
            raise ConfigError(
                f"{p}.noise_hold_steps", self.noise_hold_steps, "1 when noise_time_constant > 0"
            )
        self.rbf.validate(f"{p}.rbf", obs_dim)
        if self.action_offset not in ACTION_OFFSETS:
            raise ConfigError(f"{p}.action_offset", self.action_offset, ", ".join(ACTION_OFFSETS))
        if self.kernel not in KERNELS:
            raise ConfigError(f"{p}.kernel", self.kernel, ", ".join(KERNELS))
        if self.critic_lr_normalized:
            if self.critic_lr >= 2.0:
                raise ConfigError(f"{p}.critic_lr", self.critic_lr, "< 2 when critic_lr_normalized")
            return
        bound = stable_lr_bound(self.gamma)
        if self.critic_lr >= bound:
            warnings.warn(
                f"learner.critic_lr={self.critic_lr} ≥ 2/(1+gamma)^2 = {bound:.4f}: the residual-"
                "gradient update is no longer guaranteed stable for normalized features",
                stacklevel=2,
            )


MAX_GRID = 20_000
"""The most features a default grid may have (B × K weights per member and joint)."""


def sized_grid(centre: torch.Tensor, scale: torch.Tensor) -> RBFConfig:
    """The default grid of a robot whose observation is not the paper's (x, ẋ): n centres per
    dimension (n^d ≤ 1000, 2 ≤ n ≤ 10) over the start box, centre ± half-width; a ConfigError
    if even n = 2 gives more than :data:`MAX_GRID` features."""
    d = len(centre)
    n = max(2, min(10, math.floor(1000 ** (1 / d) + 1e-9)))
    if n**d > MAX_GRID:
        least = f"2^{d} = {2**d} features at the least, over {MAX_GRID}"
        raise ConfigError("learner.rbf.num_centres", [10, 10], f"a grid for the robot's {d} "
                          f"observations ({least}), or a learner without one: mlp_actor_critic, "
                          "ppo, sac")  # fmt: skip
    low, high = (centre - scale).tolist(), (centre + scale).tolist()
    return RBFConfig(num_centres=[n] * d, low=low, high=high)


@LEARNERS.register("rbf_actor_critic")
class RBFActorCritic(Learner):
    """Critic V̂ = φᵀw by residual gradient, actor u = u_max·tanh(φᵀw_a) + σn; weights 0 at start.

    Buffers ``critic_weight`` = w [B, K] and ``actor_weight`` = w_a [B, K, nu], each
    contiguous, so every full-size update streams through memory once. Updates are the
    analytic eq. 9 and eq. 10 (no autograd).
    """

    config_class = RBFActorCriticConfig
    pools_envs = True
    without_autograd = True  # analytic updates

    def __init__(self, cfg: RBFActorCriticConfig, env: EnvInfo):
        if cfg.rbf == RBFConfig() and env.obs_dim != 2 and env.obs_centre is not None:
            # a copy: the run's config (and its checkpoint) keep the default, which resizes alike
            cfg = dataclasses.replace(cfg, rbf=sized_grid(env.obs_centre, env.obs_scale))
        super().__init__(cfg, env)
        cfg.validate(env.obs_dim)
        self.features = RBFFeatures(cfg.rbf)
        k, b, nu = self.features.num_features, env.batch_size, env.action_dim
        self.num_envs = n_env = env.num_envs
        if cfg.kernel == "fused" and n_env > 1:
            raise ConfigError("learner.kernel", cfg.kernel, "torch or auto when num_envs > 1")
        self.register_buffer("critic_weight", torch.zeros(b, k, dtype=torch.float64))
        self.register_buffer("actor_weight", torch.zeros(b, k, nu, dtype=torch.float64))
        # member b's generator draws the noise of its K robots: [B, K·nu] per step
        if cfg.noise_time_constant:
            decay = math.exp(-env.dt / cfg.noise_time_constant)
            self.noise = OUNoise(env.seeds, nu * n_env, decay)
        else:
            self.noise = NoiseTable(env.seeds, nu * n_env, cfg.noise_hold_steps)
        rows = b * n_env  # traces are per robot: each belongs to one robot's trajectory
        if cfg.actor_trace:
            self.register_buffer("actor_trace", torch.zeros(rows, k, nu, dtype=torch.float64))
        if cfg.critic_trace:
            self.register_buffer("critic_trace", torch.zeros(rows, k, dtype=torch.float64))
        self.gamma = cfg.gamma
        self.v_max = max_value(cfg.gamma)  # rewards in [0, 1]
        self.register_buffer("reinit_features", self.features(env.reinit_observation))
        self._cached: tuple[torch.Tensor, torch.Tensor] | None = (
            None  # (x', φ(x')) of the last update
        )
        self.prior: LQROffset | None = None  # u_LQR(x) with action_offset: lqr; set by bind()
        self._fused = None
        if cfg.kernel == "fused" or (cfg.kernel == "auto" and n_env == 1):
            try:
                self._fused = rbf_fused.FusedKernel(self)
            except ImportError as e:  # not built (no C compiler), or a stale build
                if cfg.kernel == "fused":
                    raise ConfigError("learner.kernel", cfg.kernel, f"torch or auto ({e})") from e
        self.kernel = "torch" if self._fused is None else "fused"
        """The kernel that runs the steps (``auto`` resolved)."""

    def bind(self, env) -> RBFActorCritic:
        """Read the robot's LQR law if ``action_offset: lqr`` asks for it."""
        if self.cfg.action_offset == "lqr":
            self.prior = LQROffset(env.robot, env.dt)
        return self

    def _features(self, obs: torch.Tensor, phi_of=None) -> torch.Tensor:
        """φ(obs), reusing φ(x') of the last update for the rows of obs that equal x'.

        After a step only the re-initialised members have a new state, so only their
        rows are recomputed (by ``phi_of``, default :attr:`features`), in place (nothing else
        holds φ(x') once the update used it).
        """
        phi_of = phi_of or self.features
        if self._cached is None:
            return phi_of(obs)
        prev_obs, prev_phi = self._cached
        if obs is prev_obs:
            return prev_phi
        if prev_phi.is_inference() and not torch.is_inference_mode_enabled():
            return phi_of(obs)  # made in the trainer's inference mode: not writable here
        changed = (obs != prev_obs).any(-1).nonzero().flatten()
        if len(changed) == len(obs):
            return phi_of(obs)
        return prev_phi.index_copy_(0, changed, phi_of(obs[changed]))

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        """Also reads checkpoints written before the split: one ``weight`` [B, K, 1 + nu]."""
        joint = state_dict.pop(prefix + "weight", None)
        if joint is not None:
            state_dict[prefix + "critic_weight"] = joint[..., 0].contiguous()
            state_dict[prefix + "actor_weight"] = joint[..., 1:].contiguous()
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """V̂(x) [B] with the current weights."""
        return linear_value(self.features(obs), self.critic_weight)

    def policy(self, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic torque u_max·tanh(A(x)) [B, …, nu] for obs [B, …, d] (no noise)."""
        phi = self.features(obs)
        if phi.dim() == 2:
            pre = actor_preactivation(phi, self.actor_weight)
        else:  # [B, S, K] @ [B, K, nu]: member b's weights at its S states
            pre = torch.matmul(phi.flatten(1, -2), self.actor_weight).reshape(*phi.shape[:-1], -1)
        u = self.cfg.u_max * torch.tanh(pre)
        return u if self.prior is None else self.prior(obs) + u

    def export_policy(self, member: int, limit: torch.Tensor) -> RBFPolicy:
        """Member ``member``'s actor u = clip(u_max·tanh(φ(x)ᵀw_a), ±min(limit, u_max))."""
        if self.prior is not None:
            allowed = "none to export (a residual RBF run is not exported yet)"
            raise ConfigError("learner.action_offset", self.cfg.action_offset, allowed)
        u_max, feats = self.cfg.u_max, self.features
        limit = torch.clamp(limit.to(torch.float64), max=u_max)
        return RBFPolicy(feats.centres, feats.size, self.actor_weight[member], u_max, limit)

    def act(self, td: TensorDictBase) -> TensorDictBase:
        """u = u_max·tanh(A(x)) + σ·n (eq. 11), σ from V̂(x)."""
        cfg = self.cfg
        if self._fused is not None:
            self._fused.act(self, td)
            return td
        phi = self._features(td["observation"])
        w, w_a = self.critic_weight, self.actor_weight
        b, k = w.shape[0], self.num_envs  # phi [B·K, F]: member b's K robots
        rows = phi.view(b, k, -1)
        value = torch.bmm(rows, w.unsqueeze(-1)).view(b * k)  # V̂ = φᵀw (eq. 2)
        pre = torch.bmm(rows, w_a).view(b * k, -1)  # A = φᵀw_a
        sigma = noise_std(value, cfg.sigma0, self.v_max, cfg.sigma_floor)
        n = self.noise.next()  # [B, K·nu]
        if k > 1:
            n = n.reshape(b * k, -1)
        u = perturbed_action(pre, cfg.u_max, sigma, n)
        if cfg.clip_action:
            u = u.clamp(-cfg.u_max, cfg.u_max)
        if self.prior is not None:  # the learned part is added to the LQR's torque
            u = u + self.prior(td["observation"])
        for key, x in (("features", phi), ("state_value", value), ("noise_std", sigma),
                       ("noise", n), ("action", u)):  # fmt: skip
            td.set(key, x)  # (one set each costs less than one td.update)
        return td

    def update(self, td: TensorDictBase) -> TensorDictBase:
        """δ (eq. 6), then the critic (eq. 9) and actor (eq. 10) steps, each member on its own.

        Also writes ``td_direction`` = φ(x) − γφ(x'), for the conditioning diagnostic.
        """
        cfg = self.cfg
        if self._fused is not None:
            self._fused.update(self, td)  # its traces cut at a failure, here at a truncation
            if cfg.actor_trace or cfg.critic_trace:
                nxt = td["next"]
                cut_traces(self, trajectory_ends(nxt, nxt["terminated"].reshape(-1)))
            return td
        phi, nxt = td["features"], td["next"]
        failed, reward = (x if x.dim() == 1 else x.reshape(-1)  # [B, 1] from an env's step
                          for x in (nxt["terminated"], nxt["reward"]))  # fmt: skip
        if cfg.failure_penalty:
            reward = reward - cfg.failure_penalty * failed
        next_obs = nxt["observation"]
        next_phi = self.features(next_obs)
        self.__dict__["_cached"] = (next_obs, next_phi)  # plain attribute, not a module one
        terminal = None
        if cfg.failure_value == "zero":
            terminal = failed
        elif cfg.failure_value == "reinit":
            next_phi = torch.where(failed[:, None], self.reinit_features, next_phi)
        direction = residual_direction(phi, next_phi, cfg.gamma, terminal)
        w = self.critic_weight
        if self.num_envs > 1:  # member b's w for each of its K robots
            w = w.repeat_interleave(self.num_envs, 0)
        delta = reward - linear_value(direction, w)  # eq. 6
        if (
            self.num_envs > 1
            or cfg.critic_trace
            or cfg.critic_lr_normalized
            or cfg.actor_trace
            or cfg.actor_tanh_gradient
        ):
            self._robust_steps(phi, direction, delta, td["noise"], trajectory_ends(nxt, failed))
        else:
            residual_gradient_step(self.critic_weight, delta, direction, cfg.critic_lr)  # eq. 9
            actor_step(self.actor_weight, delta, td["noise"], phi, cfg.actor_lr)  # eq. 10
        td.set("td_error", delta)
        td.set("td_direction", direction)
        return td

    def _robust_steps(self, phi, direction, delta, noise, ends) -> None:
        """Eq. 9 and 10 with the optional switches: traces, normalized η, tanh gradient; the
        traces of the rows in ``ends`` (a failure or a truncation) are cut after the step.

        With K robots per member, each robot's step is formed as for one robot and the
        member's weights move by the mean of its K steps.
        """
        cfg = self.cfg
        lr = cfg.critic_lr
        if cfg.critic_lr_normalized:  # η/‖φ − γφ'‖²: the step removes the fraction η of δ
            lr = cfg.critic_lr / direction.square().sum(-1).clamp_min(1e-12)
        critic_dir = direction
        if cfg.critic_trace:
            critic_dir = self.critic_trace.mul_(cfg.gamma * cfg.critic_trace).add_(direction)
        if self.num_envs == 1:
            residual_gradient_step(self.critic_weight, delta * lr, critic_dir, 1.0)  # eq. 9
        else:
            step = torch.nan_to_num(delta * lr, nan=0.0, posinf=0.0, neginf=0.0)
            self.critic_weight.add_(self._mean(step[:, None] * critic_dir))  # eq. 9, pooled
        n = noise
        if cfg.actor_tanh_gradient:  # ∂u/∂w_a = u_max(1 − tanh²A)φ, folded into n per joint
            w_a = self.actor_weight
            if self.num_envs > 1:
                w_a = w_a.repeat_interleave(self.num_envs, 0)
            pre = actor_preactivation(phi, w_a)
            n = n * (cfg.u_max * (1.0 - torch.tanh(pre).square()))
        step = torch.nan_to_num(delta, nan=0.0, posinf=0.0, neginf=0.0).mul_(cfg.actor_lr)
        if cfg.actor_trace:
            z = self.actor_trace.mul_(cfg.gamma * cfg.actor_trace)
            z.addcmul_(phi.unsqueeze(-1), n.unsqueeze(-2))
            if self.num_envs == 1:
                self.actor_weight.add_(z * step[:, None, None])  # eq. 10 along the trace
            else:
                self.actor_weight.add_(self._mean(z * step[:, None, None]))
        elif self.num_envs == 1:
            actor_step(self.actor_weight, delta, n, phi, cfg.actor_lr)  # eq. 10
        else:
            dw = phi.unsqueeze(-1) * (step.unsqueeze(-1) * n).unsqueeze(-2)
            self.actor_weight.add_(self._mean(dw))  # eq. 10, pooled
        cut_traces(self, ends)

    def _mean(self, per_robot: torch.Tensor) -> torch.Tensor:
        """[B·K, …] → [B, …]: the mean over each member's K robots."""
        return per_robot.view(-1, self.num_envs, *per_robot.shape[1:]).mean(1)


def cut_traces(learner: RBFActorCritic, ends: torch.Tensor) -> None:
    """Zero the actor and critic traces of the rows in ``ends`` [B]: a failure or a
    truncation ends the trajectory a trace belongs to."""
    if ends.any():
        for name in ("actor_trace", "critic_trace"):
            trace = getattr(learner, name, None)
            if isinstance(trace, torch.Tensor):
                trace[ends] = 0.0

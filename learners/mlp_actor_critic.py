"""The seed paper's actor-critic with MLPs: residual-gradient critic, noise-perturbed actor.

Same algorithm as :mod:`learners.rbf_actor_critic`, with V̂(x) and A(x) each a
:class:`learners.mlp.BatchedMLP` (one net per batch member) instead of φ(x)ᵀw, so it scales
to several joints (state 2·nv, torque nv, a torque scale per joint). The critic minimises
½δ² through both V̂(x) and V̂(x') (δ and ∂½δ²/∂V̂ from :class:`learners.losses.ResidualGradientLoss`);
the actor takes the perturbation step of eq. 10 along ∂A/∂w_a. Both gradients are backpropagated
through the nets with autograd's derivative kernels (:meth:`learners.mlp.BatchedMLP.row_grads`).

With ``num_envs`` = K robots per member, each robot's step is computed as if it were alone
(per-robot gradients, normalisation, clip and actor trace), and the member moves by the mean of
its K steps. A robot's gradient of a layer's weights is the outer product of the layer's input
and the gradient at its output, from one batched pass over the rows: no weights copied per robot.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule

from framework.commands import observed
from framework.errors import ConfigError
from framework.learner import LEARNERS, EnvInfo, Learner, LearnerConfig, trajectory_ends
from learners.actors import noise_std
from learners.critics import max_value
from learners.losses import ResidualGradientLoss
from learners.mlp import ACTIVATIONS, BatchedMLP, ValueNet, member_norm, row_norms2, row_sums
from learners.mlp_policy import MLPPolicy, member_policy
from learners.noise import NoiseTable, OUNoise
from learners.rbf_actor_critic import FAILURE_VALUES
from learners.residual import LQROffset

REFERENCES = ("none", "equilibrium")
ACTION_OFFSETS = (*REFERENCES, "lqr")
"""Where the nets' input is centred and what the actor's torque is added to."""
OPTIMIZERS = ("sgd", "adam")
CRITIC_STREAM, ACTOR_STREAM = 1, 2
"""Generator streams of the critic's and the actor's initial weights (see learners.mlp)."""


@dataclass
class MLPActorCriticConfig(LearnerConfig):
    """Parameters of the MLP actor-critic (the paper's sec. I with MLPs for V̂ and A)."""

    name: str = "mlp_actor_critic"
    gamma: float = 0.8
    """Discount factor γ, in (0, 1); V_max = 1/(1 − γ)."""
    critic_lr: float = 0.01
    """Critic learning rate η of the residual-gradient step on ½δ² (eq. 7–9)."""
    actor_lr: float = 0.001
    """Actor learning rate η_A of w_a ← w_a + η_A δ Σ_j n_j ∂A_j/∂w_a (eq. 10); at start A moves
    by η_A δ (‖h‖² + 1) n per step (h: last hidden layer), so keep η_A·width ≪ 1."""
    hidden: list[int] = field(default_factory=lambda: [64, 64])
    """Hidden layer widths of both nets ([] = V̂ and A linear in the scaled observation)."""
    actor_hidden: list[int] | None = None
    """The actor's own hidden widths ([]: A linear in the scaled observation, a saturated linear
    feedback); null: ``hidden``."""
    activation: str = "tanh"
    """Hidden-layer activation: tanh, relu, elu, silu or softplus."""
    zero_output: bool = True
    """Start each net's last layer at 0, so V̂ = A = 0 at start (the paper's zero weights)."""
    obs_scale: list[float] | None = None
    """The observation is divided by this [obs_dim] before both nets (null = 1)."""
    obs_center: str = "none"
    """none, or equilibrium: the nets see (x − x_eq)/obs_scale, x_eq the robot's equilibrium
    (``robot.equilibrium()``, as pinrl-linearize uses)."""
    action_offset: str = "none"
    """none, equilibrium: u = τ_eq + u_max tanh(A(x)) + σn, clipped to τ_eq ± u_max; τ_eq
    holds the equilibrium (gravity compensation there; 0 for the paper's pendulum); or lqr:
    u = u_LQR(x) + …, residual learning on the robot's LQR (learners/residual.py)."""
    u_max: Any = None
    """Torque scale u_max per joint (eq. 11): null = the robot's effort limits, a number for
    every joint, or a list [nu]."""
    sigma0: float = 0.106
    """σ0 as a fraction of u_max, the same for every joint: σ_j = σ0·u_max_j·(schedule);
    0.106 = the paper's 0.53 N·m at u_max = 5."""
    sigma_floor: float = 0.08
    """Lower clip of σ/σ0 (the paper's 0.08)."""
    noise_time_constant: float = 0.0
    """τ (s) of Ornstein–Uhlenbeck noise n_k = a n_{k−1} + √(1−a²) ε_k, a = e^{−dt/τ}; 0 = white."""
    failure_value: str = "zero"
    """V̂(x') at a failure: zero (terminal), reinit (bootstrap through the re-initial state)
    or next (the failed state's own V̂, as if nothing happened)."""
    failure_penalty: float = 0.0
    """Subtracted from the reward on the failing step (0 = the paper's reward only)."""
    clip_action: bool = True
    """Clip u to ±u_max per joint after adding the noise."""
    critic_optimizer: str = "sgd"
    """sgd (w ← w − η ∂½δ²/∂w, eq. 9's rule) or adam (elementwise, so still per member)."""
    critic_lr_normalized: bool = False
    """sgd step η/‖∂δ/∂w‖² (NLMS: removes about the fraction η of δ; η < 2) instead of η."""
    actor_trace: float = 0.0
    """λ_A: actor trace z ← γλ_A z + Σ_j n_j ∂A_j/∂w_a, w_a ← w_a + η_A δ z, 0 at a failure
    or a truncation (0 = eq. 10)."""
    grad_clip: float = 0.0
    """Per-member bound on the norm of each net's step direction: the critic's (normalized)
    ∂½δ²/∂w and the actor's δ·Σ_j n_j ∂A_j/∂w_a (δ·z with a trace); 0 = off."""

    def validate(self, obs_dim: int | None = None, action_dim: int | None = None) -> None:
        """Refuse values outside the algorithm's domain."""
        p = "learner"
        if not (0.0 < self.gamma < 1.0):
            raise ConfigError(f"{p}.gamma", self.gamma, "0 < gamma < 1")
        for name in ("critic_lr", "sigma0"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"{p}.{name}", value, "a finite number > 0")
        for name in ("actor_lr", "grad_clip", "noise_time_constant"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"{p}.{name}", value, "a finite number ≥ 0")
        if not (0.0 <= self.sigma_floor <= 1.0):
            raise ConfigError(f"{p}.sigma_floor", self.sigma_floor, "0 ≤ sigma_floor ≤ 1")
        for name in ("hidden", "actor_hidden"):
            widths = getattr(self, name)
            if widths is not None and any(int(h) < 1 for h in widths):
                raise ConfigError(f"{p}.{name}", widths, "a list of widths ≥ 1")
        if self.activation not in ACTIVATIONS:
            raise ConfigError(f"{p}.activation", self.activation, ", ".join(ACTIVATIONS))
        if self.failure_value not in FAILURE_VALUES:
            raise ConfigError(f"{p}.failure_value", self.failure_value, ", ".join(FAILURE_VALUES))
        if self.obs_center not in REFERENCES:
            raise ConfigError(f"{p}.obs_center", self.obs_center, ", ".join(REFERENCES))
        if self.action_offset not in ACTION_OFFSETS:
            raise ConfigError(f"{p}.action_offset", self.action_offset, ", ".join(ACTION_OFFSETS))
        if self.critic_optimizer not in OPTIMIZERS:
            raise ConfigError(f"{p}.critic_optimizer", self.critic_optimizer, ", ".join(OPTIMIZERS))
        if not (0.0 <= self.actor_trace <= 1.0):
            raise ConfigError(f"{p}.actor_trace", self.actor_trace, "0 ≤ lambda ≤ 1")
        if self.critic_lr_normalized and (self.critic_optimizer != "sgd" or self.critic_lr >= 2):
            raise ConfigError(
                f"{p}.critic_lr_normalized", True, "only with critic_optimizer=sgd, critic_lr < 2"
            )
        if self.obs_scale is not None:
            ok = all(math.isfinite(s) and s > 0 for s in self.obs_scale)
            if not ok or (obs_dim is not None and len(self.obs_scale) != obs_dim):
                raise ConfigError(
                    f"{p}.obs_scale", self.obs_scale, f"null or {obs_dim} numbers > 0"
                )
        if self.u_max is not None:
            u = list(self.u_max) if isinstance(self.u_max, list | tuple) else [self.u_max]
            ok = all(isinstance(x, int | float) and math.isfinite(x) and x > 0 for x in u)
            if not ok or (action_dim is not None and len(u) not in (1, action_dim)):
                raise ConfigError(
                    f"{p}.u_max", self.u_max, f"null, a number > 0 or {action_dim} numbers > 0"
                )


@LEARNERS.register("mlp_actor_critic")
class MLPActorCritic(Learner):
    """Critic V̂(x) and actor A(x) as B independent MLPs; u = u_max ⊙ (tanh A(x) + σn/u_max).

    ``critic_loss`` (a TorchRL ``LossModule``) owns the critic; its value network reads
    ``observation`` and writes ``state_value``. The critic's optimizer state (adam) is
    kept in the learner's ``state_dict`` as extra state, so checkpoints resume exactly.
    """

    config_class = MLPActorCriticConfig
    pools_envs = True

    def __init__(self, cfg: MLPActorCriticConfig, env: EnvInfo):
        super().__init__(cfg, env)
        cfg.validate(env.obs_dim, env.action_dim)
        f64, nu = torch.float64, env.action_dim
        self.b, self.k = env.batch_size, env.num_envs  # B members, K robots each
        scale = torch.ones(env.obs_dim) if cfg.obs_scale is None else torch.tensor(cfg.obs_scale)
        self.obs_scale = scale.to(f64)
        self.obs_center = torch.zeros(env.obs_dim, dtype=f64)  # x_c; set by bind()
        self.action_offset = torch.zeros(nu, dtype=f64)  # τ_eq; set by bind()
        self.prior: LQROffset | None = None  # u_LQR(x) with action_offset: lqr; set by bind()
        if cfg.u_max is None:
            u_max = torch.as_tensor(env.action_max, dtype=f64).reshape(nu)
        else:
            u_max = torch.as_tensor(cfg.u_max, dtype=f64).reshape(-1).expand(nu).clone()
        self.u_max = u_max  # [nu]
        sizes = [env.obs_dim, *cfg.hidden]
        critic = BatchedMLP(env.seeds, [*sizes, 1], cfg.activation, CRITIC_STREAM, cfg.zero_output)
        actor_hidden = cfg.hidden if cfg.actor_hidden is None else cfg.actor_hidden
        actor_sizes = [env.obs_dim, *actor_hidden, nu]
        self.actor = BatchedMLP(
            env.seeds, actor_sizes, cfg.activation, ACTOR_STREAM, cfg.zero_output
        )
        value_net = TensorDictModule(
            ValueNet(critic, self.obs_scale, self.obs_center),
            in_keys=["observation"],
            out_keys=["state_value"],
        )
        self.critic_loss = ResidualGradientLoss(value_net, cfg.gamma)
        optim = torch.optim.Adam if cfg.critic_optimizer == "adam" else torch.optim.SGD
        # foreach, not fused (its rounding depends on B); sgd's step is written in _critic_step
        self.critic_optimizer = optim(self.critic.parameters(), lr=cfg.critic_lr, foreach=True)
        if cfg.noise_time_constant:  # member b's draws for its K robots
            decay = math.exp(-env.dt / cfg.noise_time_constant)
            self.noise = OUNoise(env.seeds, nu * self.k, decay)
        else:
            self.noise = NoiseTable(env.seeds, nu * self.k)
        self._trace_names = []
        for i, p in enumerate(self.actor.parameters() if cfg.actor_trace else []):
            self._trace_names.append(name := f"actor_trace_{i}")  # one per robot: [B·K, …]
            self.register_buffer(name, torch.zeros_like(p).repeat_interleave(self.k, 0))
        self.gamma = cfg.gamma
        self.v_max = max_value(cfg.gamma)  # rewards in [0, 1]
        self.reinit_observation = torch.as_tensor(env.reinit_observation, dtype=f64)
        self._tape = None  # act's actor pass, for the update that follows (see _actor_tape)

    def bind(self, env) -> MLPActorCritic:
        """Read the robot's equilibrium if ``obs_center`` or ``action_offset`` asks for it, or
        its LQR law (``action_offset: lqr``)."""
        cfg = self.cfg
        if cfg.action_offset == "lqr":
            self.prior = LQROffset(env.robot, env.dt)
        if "equilibrium" not in (cfg.obs_center, cfg.action_offset):
            return self
        from framework.control.linearize import equilibrium

        eq = equilibrium(env.robot)
        f64 = torch.float64
        if cfg.obs_center == "equilibrium":
            q, v = torch.as_tensor(eq.q, dtype=f64), torch.as_tensor(eq.v, dtype=f64)
            self.obs_center.copy_(observed(env.robot, q[None], v[None])[0])
        if cfg.action_offset == "equilibrium":
            self.action_offset.copy_(torch.as_tensor(eq.tau, dtype=f64))
        return self

    @property
    def actor_traces(self) -> list[torch.Tensor]:
        """z per actor weight tensor (empty without ``actor_trace``)."""
        return [self._buffers[name] for name in self._trace_names]

    @property
    def critic(self) -> BatchedMLP:
        """The critic's nets (held by ``critic_loss``): scaled x [B, obs_dim] → V̂ [B, 1]."""
        return self.critic_loss.value_network.module.mlp

    def _members(self, net: BatchedMLP, obs: torch.Tensor) -> torch.Tensor:
        """net((x − x_c)/obs_scale) on the env's rows [B·K, d]: member b's net on its K robots."""
        x = (obs - self.obs_center) / self.obs_scale
        if self.k == 1:
            return net(x)
        return net(x.view(-1, self.k, x.shape[-1])).reshape(x.shape[0], -1)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """V̂(x) [B·K] at the env's rows, with the current weights."""
        return self._members(self.critic, obs).squeeze(-1)

    def preactivation(self, obs: torch.Tensor) -> torch.Tensor:
        """A(x) [B·K, nu] at the env's rows."""
        return self._members(self.actor, obs)

    def policy(self, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic torque τ_eq + u_max·tanh(A(x)) [B, …, nu] (no noise)."""
        a = self.actor((obs - self.obs_center) / self.obs_scale)
        return self.offset(obs) + self.u_max * torch.tanh(a)

    def offset(self, obs: torch.Tensor) -> torch.Tensor:
        """τ_eq (or 0), or u_LQR(x) with ``action_offset: lqr``: what the learned part adds to."""
        return self.action_offset if self.prior is None else self.prior(obs)

    def export_policy(self, member: int, limit: torch.Tensor) -> MLPPolicy:
        """Member ``member``'s actor (eq. 11 without noise) as a standalone module."""
        return member_policy(self.actor, member, len(self.u_max), self.obs_center, self.obs_scale,
                             self.action_offset, self.u_max, limit, self.prior)  # fmt: skip

    def act(self, td: TensorDictBase) -> TensorDictBase:
        """u = u_max ⊙ tanh(A(x)) + σ ⊙ n (eq. 11), σ = u_max·σ0·clip((V_max − V̂)/V_max).

        ``noise_std`` is σ/u_max [B] (a fraction of u_max, the same for every joint).
        """
        cfg = self.cfg
        obs = td["observation"]
        x = self._scaled(obs).view(self.b, self.k, -1)
        value = self.critic.taped(x)[0].reshape(-1)
        sigma = noise_std(value, cfg.sigma0, self.v_max, cfg.sigma_floor)  # fraction of u_max
        n = self.noise.next().reshape(-1, self.u_max.shape[0])
        a = self._actor_tape(obs, x)[0].reshape(n.shape)
        u = self.u_max * torch.addcmul(torch.tanh(a), sigma[:, None], n)
        if cfg.clip_action:
            u = torch.clamp(u, -self.u_max, self.u_max)
        u = u + self.offset(obs)
        td.update({"state_value": value, "noise_std": sigma, "noise": n, "action": u})
        return td

    def _actor_tape(self, obs: torch.Tensor, x: torch.Tensor | None = None):
        """The actor's ``taped`` pass at x [B·K, d] (``x``: scaled, [B, K, d]): act's, kept for
        the update while x and the actor's weights are unchanged (their version counters)."""
        key = (obs._version, [p._version for layer in self.actor.layers() for p in layer])
        if self._tape is not None and self._tape[0] is obs and self._tape[1:3] == key:
            return self._tape[3]
        tape = self.actor.taped(self._scaled(obs).view(self.b, self.k, -1) if x is None else x)
        self._tape = (obs, *key, tape)
        return tape

    def _scaled(self, obs: torch.Tensor) -> torch.Tensor:
        """(x − x_c)/obs_scale, what both nets read."""
        return (obs - self.obs_center) / self.obs_scale

    @torch.no_grad()
    def update(self, td: TensorDictBase) -> TensorDictBase:
        """δ (eq. 6) by the residual-gradient loss, then the critic and actor steps.

        A member whose δ is not finite (a diverged transition) gets a zero gradient (with
        adam its moments still move it); its ``td_error`` is NaN.
        """
        cfg, b, k = self.cfg, self.b, self.k
        failed = td["next", "terminated"].reshape(-1)
        reward = td["next", "reward"].reshape(-1)
        if cfg.failure_penalty:
            reward = reward - cfg.failure_penalty * failed
        finite = torch.isfinite(reward)
        next_obs = td["next", "observation"]
        terminated = failed if cfg.failure_value == "zero" else torch.zeros_like(failed)
        if cfg.failure_value == "reinit":
            next_obs = torch.where(failed[:, None], self.reinit_observation, next_obs)
        obs = td["observation"]
        actor = self._actor_tape(obs)
        self._tape = None  # the weights move below
        pairs = torch.stack((obs, next_obs), 1).view(b, 2 * k, -1)  # rows x_1, x'_1, x_2, …
        values, critic_in, critic_out = self.critic.taped(self._scaled(pairs))
        v, v_next = values.view(-1, 2).unbind(1)
        r = torch.where(finite, reward, 0.0)
        delta = self.critic_loss.td_error(v, v_next, r, terminated)
        # ∂½δ²/∂V̂ at both rows, backpropagated row by row (eq. 7)
        grad = torch.stack(self.critic_loss.value_grads(delta, terminated), 1).view_as(values)
        critic_grads = self.critic.row_grads(critic_in, critic_out, grad)
        # ∂(Σ_j n_j A_j)/∂A = n: its backpropagation gives Σ_j n_j ∂A_j/∂w_a (eq. 10)
        actor_grads = self.actor.row_grads(actor[1], actor[2], td["noise"].view(b, k, -1))
        self._critic_step(delta, finite, critic_in, critic_grads)
        self._actor_step(torch.where(finite, delta, 0.0), finite, actor[1], actor_grads)
        if cfg.actor_trace:  # a failure or a truncation ends the trajectory z belongs to
            rows = trajectory_ends(td["next"], failed).nonzero().view(-1)
            if len(rows):
                for z in self.actor_traces:
                    z.index_fill_(0, rows, 0.0)
        td.set("td_error", torch.where(finite, delta, torch.nan))
        return td

    def _critic_step(self, delta, finite, inputs, grads) -> None:
        """One optimizer step along the mean of the member's K robot residual gradients
        ∂½δ²/∂w (eq. 9 for sgd), each normalised and clipped as if the robot were alone: only
        their norms and scaled sum are formed (:func:`row_norms2`, :func:`row_sums`)."""
        cfg = self.cfg
        if cfg.critic_lr_normalized or cfg.grad_clip:
            norm2 = row_norms2(inputs, grads, 2)  # ‖∂½δ²/∂w‖² per robot
        if cfg.critic_lr_normalized:  # ∂½δ²/∂w = δ ∂δ/∂w: scale by δ²/‖∂½δ²/∂w‖²
            scale = torch.where(finite, delta.square() / norm2.clamp_min(1e-300), 0.0)
        else:
            scale = finite.to(torch.float64)  # [B·K]
        if cfg.grad_clip:  # the norm of the (normalized) robot step
            norm = norm2.sqrt() * (scale if cfg.critic_lr_normalized else 1.0)
            scale = scale * (cfg.grad_clip / norm.clamp_min(1e-300)).clamp(max=1.0)
        rows = scale.repeat_interleave(2).view(self.b, -1)  # x_j's and x'_j's
        params = [p for part in zip(*self.critic.layers()) for p in part]
        if cfg.critic_optimizer == "sgd":  # torch.optim.SGD's w ← w − η g, written in place
            lr = self.critic_optimizer.param_groups[0]["lr"]
            row_sums(inputs, grads, rows, into=params, alpha=-lr / self.k)  # the robots' mean
            return
        for p, g in zip(params, row_sums(inputs, grads, rows)):
            p.grad = g if self.k == 1 else g.div_(self.k)  # the mean over the member's robots
        self.critic_optimizer.step()
        for p in params:
            p.grad = None

    def _actor_step(self, step, finite, inputs, grads) -> None:
        """w_a ← w_a + η_A δ Σ_j n_j ∂A_j/∂w_a (eq. 10; δ·z with a trace), the mean of the
        member's K robot steps, each clipped as if the robot were alone."""
        cfg, b, k = self.cfg, self.b, self.k
        clip, lr = cfg.grad_clip, cfg.actor_lr / k
        params = [p for part in zip(*self.actor.layers()) for p in part]
        if not cfg.actor_trace:  # robot j's direction: (h_j ⊗ g_j, g_j) per layer
            if clip:
                norm = row_norms2(inputs, grads, 1).sqrt() * step.abs()
                step = step * finite * (clip / norm.clamp_min(1e-300)).clamp(max=1.0)
            row_sums(inputs, grads, step.view(b, k), into=params, alpha=lr)
            return
        decay, traces = cfg.gamma * cfg.actor_trace, self.actor_traces
        n = len(inputs)
        for z, h, g in zip(traces[:n], inputs, grads):  # z ← γλ_A z + h ⊗ g
            z.baddbmm_(h.view(b * k, -1, 1), g.view(b * k, 1, -1), beta=decay)
        for z, g in zip(traces[n:], grads):
            torch.add(g.view(z.shape), z, alpha=decay, out=z)
        if clip:
            norm = member_norm(traces) * step.abs()
            step = step * finite * (clip / norm.clamp_min(1e-300)).clamp(max=1.0)
        for p, z in zip(params, traces):  # Σ_j step_j z_j over the member's K robots
            if k == 1:
                p.addcmul_(z, step.view(-1, 1, 1), value=lr)
            else:
                p.view(b, 1, -1).baddbmm_(step.view(b, 1, k), z.view(b, k, -1), alpha=lr)

    def get_extra_state(self) -> dict:
        """The critic optimizer's state (adam's moments and step count; empty for sgd)."""
        return {"critic_optimizer": copy.deepcopy(self.critic_optimizer.state_dict())}

    def set_extra_state(self, state: dict) -> None:
        """Inverse of :meth:`get_extra_state`."""
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])

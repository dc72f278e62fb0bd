"""PPO's settings (:class:`PPOConfig`) and their domain: ``learner=ppo`` (learners/ppo.py)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from framework.control.softened import check_prior
from framework.errors import ConfigError
from framework.learner import LearnerConfig
from learners.mlp import ACTIVATIONS

OFFSETS = ("none", "equilibrium", "lqr")
"""What the sampled action is added to (``action_offset``)."""


@dataclass
class PPOConfig(LearnerConfig):
    """Clipped PPO with GAE; one policy per seed, K robots each."""

    name: str = "ppo"
    gamma: float = 0.99
    """Discount factor γ, in (0, 1]."""
    lmbda: float = 0.95
    """GAE's λ, in (0, 1]."""
    clip_epsilon: float = 0.2
    """ε of the clipped ratio, > 0."""
    rollout_steps: int = 64
    """T: control steps per rollout; each member learns from its K × T transitions."""
    epochs: int = 4
    """Passes over each rollout."""
    minibatch_size: int = 64
    """Transitions of one member per Adam step (≤ K × T)."""
    lr: float = 3e-4
    """Adam's learning rate (actor and critic)."""
    entropy_coef: float = 0.0
    """Weight of the entropy bonus (0: none); TanhNormal has no closed-form entropy, so it is
    TorchRL's one-sample estimate −log π(ã|x), ã drawn from the member's own generator."""
    critic_coef: float = 0.5
    """Weight of the value loss (½(V − V_target)²)."""
    max_grad_norm: float = 1.0
    """Bound on each member's gradient norm per step (0: no clip)."""
    hidden: list[int] = field(default_factory=lambda: [64, 64])
    """Hidden layer widths of both nets."""
    activation: str = "tanh"
    """Hidden activation: tanh, relu, elu, silu or softplus."""
    u_max: list[float] | None = None
    """Action bound per joint (the TanhNormal's ±u_max); null: the robot's effort limit."""
    init_std: float = 0.5
    """The policy's initial standard deviation before the tanh, as a fraction of 1 (tanh units)."""
    state_dependent_scale: bool = True
    """true: the actor net outputs the scale with the loc; false: one learned scale per member
    and joint, whatever the state (as TorchRL's AddStateIndependentNormalScale in its PPO
    examples)."""
    explore_until: float = 1.0
    """Fraction of the run during which the policy samples and learns; after it, each member
    acts with its mean action u_max·tanh(loc(x)) and learns no more (the deployed controller,
    on the run's own robots, starts and pushes). 1: explore and learn throughout."""
    anneal_lr: bool = False
    """Decay the learning rate linearly to 0 over the run (TorchRL's PPO examples' anneal_lr)."""
    action_offset: str = "none"
    """none; equilibrium: u = τ_eq + the sampled action (τ_eq holds the robot's equilibrium);
    or lqr: u = u_LQR(x) + the sampled action (residual on the robot's LQR)."""
    prior_gain_scale: list[float] | None = None
    """With action_offset lqr: g, one per actuator (> 0), the prior's correction −K δx scaled to
    −diag(g) K δx (framework/control/softened.py); null: g = 1."""
    prior_clip: list[float] | None = None
    """With action_offset lqr: c, one per actuator (N·m, > 0), the prior's correction clipped to
    ±c; null: not clipped."""

    def validate(self, obs_dim: int | None = None, batch: int | None = None) -> None:
        """Refuse values outside PPO's domain (``batch``: the K × T transitions of a member)."""
        p = "learner"
        for name in ("gamma", "lmbda"):
            v = getattr(self, name)
            if not (0.0 < v <= 1.0):
                raise ConfigError(f"{p}.{name}", v, "0 < value ≤ 1")
        for name in ("clip_epsilon", "lr", "init_std"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{p}.{name}", v, "a finite number > 0")
        if not (0.0 < self.explore_until <= 1.0):
            raise ConfigError(f"{p}.explore_until", self.explore_until, "0 < value ≤ 1")
        for name in ("entropy_coef", "critic_coef", "max_grad_norm"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"{p}.{name}", getattr(self, name), "a number ≥ 0")
        if self.epochs < 1:
            raise ConfigError(f"{p}.epochs", self.epochs, "an integer ≥ 1")
        if self.rollout_steps < 1:
            raise ConfigError(f"{p}.rollout_steps", self.rollout_steps, "an integer ≥ 1")
        if self.minibatch_size < 1 or (batch is not None and self.minibatch_size > batch):
            raise ConfigError(f"{p}.minibatch_size", self.minibatch_size,
                              f"1 … {batch} (num_envs × rollout_steps)")  # fmt: skip
        if self.activation not in ACTIVATIONS:
            raise ConfigError(f"{p}.activation", self.activation, ", ".join(ACTIVATIONS))
        if self.action_offset not in OFFSETS:
            raise ConfigError(f"{p}.action_offset", self.action_offset, ", ".join(OFFSETS))
        check_prior(self, p)

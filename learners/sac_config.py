"""SAC's settings (:class:`SACConfig`) and their domain: ``learner=sac`` (learners/sac.py)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from framework.control.softened import check_prior
from framework.errors import ConfigError
from framework.learner import LearnerConfig
from learners.mlp import ACTIVATIONS

OFFSETS = ("none", "equilibrium", "lqr", "reference")
"""What the sampled action is added to (``action_offset``)."""


@dataclass
class SACConfig(LearnerConfig):
    """Soft actor-critic; one policy, two Q-nets and one α per seed, K robots each."""

    name: str = "sac"
    gamma: float = 0.99
    """Discount factor γ, in (0, 1)."""
    tau: float = 0.005
    """SoftUpdate's rate: θ_target ← (1 − τ) θ_target + τ θ after each Adam step, in (0, 1]."""
    lr: float = 1e-3
    """Adam's learning rate (actor, Q-nets and α)."""
    batch_size: int = 256
    """Transitions of one member per Adam step."""
    buffer_size: int = 100_000
    """Transitions kept per member (its K robots' together), ≥ batch_size."""
    replay_ratio: float = 1.0
    """Adam steps per env-step of a member (K env-steps per control step), > 0."""
    warmup_steps: int = 500
    """Control steps of uniform random actions before the first update (≥ 1)."""
    hidden: list[int] = field(default_factory=lambda: [64, 64])
    """Hidden layer widths of the actor and of each Q-net."""
    activation: str = "relu"
    """Hidden activation: tanh, relu, elu, silu or softplus."""
    alpha_init: float = 1.0
    """The entropy temperature α at the start (> 0); learned toward the target entropy."""
    target_entropy: float | None = None
    """The entropy α is tuned toward; null: −nu (TorchRL's "auto")."""
    u_max: list[float] | None = None
    """Action bound per joint (the TanhNormal's ±u_max); null: the robot's effort limit."""
    curve_every: int = 50
    """Record the learning curves every this many updates."""
    explore_until: float = 1.0
    """Fraction of the run during which the policy samples and learns; after it, each member
    acts with its mean action and learns no more (the deployed controller). 1: throughout."""
    action_offset: str = "none"
    """none: u = a; equilibrium: u = τ_eq + a; lqr: u = u_LQR(x) + a, a residual on the robot's
    LQR (learners/residual.py); reference: u = u_ref(x) + a, a residual on the swing-up's energy
    reference (framework/control/energy.py). All but none use the model; a within ±u_max."""
    prior_gain_scale: list[float] | None = None
    """With action_offset lqr: g, one per actuator (> 0), the prior's correction −K δx scaled to
    −diag(g) K δx (framework/control/softened.py); null: g = 1."""
    prior_clip: list[float] | None = None
    """With action_offset lqr: c, one per actuator (N·m, > 0), the prior's correction clipped to
    ±c; null: not clipped."""

    def validate(self) -> None:
        """Refuse values outside SAC's domain."""
        p = "learner"
        if not (0.0 < self.gamma < 1.0):
            raise ConfigError(f"{p}.gamma", self.gamma, "0 < value < 1")
        if not (0.0 < self.tau <= 1.0):
            raise ConfigError(f"{p}.tau", self.tau, "0 < value ≤ 1")
        for name in ("lr", "alpha_init", "replay_ratio"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{p}.{name}", v, "a finite number > 0")
        if self.batch_size < 1:
            raise ConfigError(f"{p}.batch_size", self.batch_size, "an integer ≥ 1")
        if self.buffer_size < self.batch_size:
            raise ConfigError(f"{p}.buffer_size", self.buffer_size,
                              f"an integer ≥ learner.batch_size = {self.batch_size}")  # fmt: skip
        for name in ("warmup_steps", "curve_every"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{p}.{name}", getattr(self, name), "an integer ≥ 1")
        if self.action_offset not in OFFSETS:
            raise ConfigError(f"{p}.action_offset", self.action_offset, ", ".join(OFFSETS))
        check_prior(self, p)
        if not (0.0 < self.explore_until <= 1.0):
            raise ConfigError(f"{p}.explore_until", self.explore_until, "0 < value ≤ 1")
        if self.activation not in ACTIVATIONS:
            raise ConfigError(f"{p}.activation", self.activation, ", ".join(ACTIVATIONS))
        if not self.hidden or min(self.hidden) < 1:
            raise ConfigError(f"{p}.hidden", list(self.hidden), "a list of widths ≥ 1")

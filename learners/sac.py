"""SAC (Haarnoja et al. 2018) from TorchRL's parts: off-policy, for the swing-up tasks.

``torchrl.objectives.SACLoss`` (twin Q, learned entropy temperature α, TD(0) target) on a
``ProbabilisticActor`` (TanhNormal over ±u_max) behind TorchRL's ``ObservationNorm`` and two
``ValueOperator`` Q-nets on the same normalisation; ``SoftUpdate`` moves the target Q-nets;
transitions are kept in a TorchRL ``ReplayBuffer`` over a ``LazyTensorStorage``. Every member
has its own nets (:class:`~learners.mlp.BatchedMLP`), its own α and learns from its own K robots
(``num_envs``):
after ``warmup_steps`` control steps of uniform actions, it takes ``replay_ratio`` Adam steps per
env-step, each on a minibatch drawn from its own robots' transitions.

Member b's exploration noise, warm-up actions, minibatch indices and the loss's reparametrised
draws come from its own generators (TorchRL would draw the last two from the global one), and
its loss terms are its own (the sum over members of each member's mean), so a member learns the
same in a batch as alone.
"""

from __future__ import annotations

import copy
import math

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.data.replay_buffers.samplers import Sampler
from torchrl.envs.transforms import ObservationNorm
from torchrl.modules import ProbabilisticActor, ValueOperator
from torchrl.objectives import SACLoss, SoftUpdate, ValueEstimators

from framework.errors import ConfigError
from framework.learner import LEARNERS, EnvInfo, Learner
from framework.seeding import member_generator
from learners.member_tanh_normal import MemberTanhNormal
from learners.mlp import BatchedMLP
from learners.mlp_policy import MLPPolicy, member_policy
from learners.noise import NoiseTable
from learners.sac_config import SACConfig

ACTOR_STREAM, Q_STREAMS, SAMPLER_STREAM, LOSS_STREAM, WARMUP_STREAM = 31, (32, 33), 34, 35, 36
CURVES = ("step", "reward", "alpha", "entropy", "loss_actor", "loss_qvalue")
"""Recorded every ``curve_every`` updates: its control step, per member the mean reward of the
minibatch, α, the entropy estimate −log π, and the actor and Q losses."""
KEYS = ("observation", "action", ("next", "observation"), ("next", "reward"),
        ("next", "terminated"), ("next", "done"))  # fmt: skip
"""What a transition stores: all that SACLoss reads."""


class QNet(nn.Module):
    """Q(x, a) [B, …] = MLP((x − loc)/scale, a/u_max): member b's Q-net on its rows, behind the
    actor's ObservationNorm (held by reference: its buffers are not the Q-net's weights)."""

    def __init__(self, mlp: BatchedMLP, u_max: torch.Tensor, norm: ObservationNorm):
        super().__init__()
        self.mlp, self.u_max, self._norm = mlp, u_max, (norm,)

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """[B, …, d], [B, …, nu] → [B, …]."""
        norm = self._norm[0]
        x = (observation - norm.loc) / norm.scale
        return self.mlp(torch.cat((x, action / self.u_max), -1)).squeeze(-1)


class MemberSampler(Sampler):
    """TorchRL sampler of [B, mb] transitions: member b's from its own robots and generator.

    The storage holds one control step's [B, K] transitions per item; member b's minibatch is
    (step, robot) pairs drawn uniformly from the steps stored, with its own generator.
    """

    def __init__(self, generators: list[torch.Generator], num_envs: int):
        super().__init__()
        self.generators, self.num_envs = generators, num_envs

    def sample(self, storage, batch_size: int):
        """Index (steps [B, mb], members [B, mb], robots [B, mb]) into the storage, and {}."""
        n, b = len(storage), len(self.generators)
        flat = torch.stack([torch.randint(n * self.num_envs, (batch_size,), generator=g)
                            for g in self.generators])  # fmt: skip
        members = torch.arange(b)[:, None].expand(b, batch_size)
        return (flat // self.num_envs, members, flat % self.num_envs), {}

    def _empty(self) -> None:
        pass

    def dumps(self, path) -> None:  # the generators are saved with the learner's state
        pass

    def loads(self, path) -> None:
        pass

    def state_dict(self) -> dict:
        """The generators' states."""
        return {"generators": [g.get_state() for g in self.generators]}

    def load_state_dict(self, state: dict) -> None:
        """Inverse of :meth:`state_dict`."""
        for g, s in zip(self.generators, state["generators"]):
            g.set_state(s)


@LEARNERS.register("sac")
class SAC(Learner):
    """B independent SAC agents (TorchRL's SACLoss, SoftUpdate, ReplayBuffer), K robots each."""

    config_class = SACConfig
    pools_envs = True

    def __init__(self, cfg: SACConfig, env: EnvInfo):
        super().__init__(cfg, env)
        cfg.validate()
        b, k, d, nu = env.batch_size, env.num_envs, env.obs_dim, env.action_dim
        self.b, self.k, self.nu, self.gamma = b, k, nu, cfg.gamma
        f64 = torch.float64
        u_max = env.action_max if cfg.u_max is None else torch.tensor(cfg.u_max, dtype=f64)
        self.register_buffer("u_max", torch.as_tensor(u_max, dtype=f64).reshape(-1).expand(nu))
        self.register_buffer("tau_max", torch.as_tensor(env.action_max, dtype=f64).reshape(-1),
                             persistent=False)  # fmt: skip
        self.norm = ObservationNorm(loc=torch.zeros(d, dtype=f64), scale=torch.ones(d, dtype=f64),
                                    in_keys=["observation"], out_keys=["observation_norm"],
                                    standard_normal=True)  # fmt: skip
        sizes = [d, *cfg.hidden]
        self.actor_net = BatchedMLP(env.seeds, [*sizes, 2 * nu], cfg.activation, ACTOR_STREAM)
        params = TensorDictModule(
            nn.Sequential(self.actor_net, NormalParamExtractor()),
            in_keys=["observation_norm"],
            out_keys=["loc", "scale"],
        )
        self.loss_noise = [member_generator(s, LOSS_STREAM) for s in env.seeds]
        self.actor = ProbabilisticActor(
            TensorDictSequential(self.norm, params), in_keys=["loc", "scale"],
            distribution_class=MemberTanhNormal,
            distribution_kwargs={"low": -self.u_max, "high": self.u_max, "noise": self._eps},
        )  # fmt: skip
        q_nets = [ValueOperator(QNet(BatchedMLP(env.seeds, [d + nu, *cfg.hidden, 1],
                                                cfg.activation, s), self.u_max, self.norm),
                                in_keys=["observation", "action"]) for s in Q_STREAMS]  # fmt: skip
        # a list of two Q-nets: TorchRL stacks their own (per-member) weights; one net expanded
        # would be re-drawn from the global generator over all members at once
        self.loss = SACLoss(self.actor, q_nets, num_qvalue_nets=2, loss_function="l2",
                            alpha_init=cfg.alpha_init, reduction="none",
                            target_entropy=-float(nu) if cfg.target_entropy is None
                            else cfg.target_entropy, scalar_output_mode="exclude")  # fmt: skip
        self.loss.make_value_estimator(ValueEstimators.TD0, gamma=cfg.gamma)
        self.loss.target_entropy  # noqa: B018 - registers its buffer now (a checkpoint holds it)
        # one α per member: SACLoss's scalar log α, given the members' dim (its terms broadcast)
        self.loss.log_alpha = nn.Parameter(torch.full((b, 1), math.log(cfg.alpha_init), dtype=f64))
        self.target = SoftUpdate(self.loss, tau=cfg.tau)
        self.params = [p for p in self.loss.parameters() if p.requires_grad]
        self.optimizer = torch.optim.Adam(self.params, lr=cfg.lr, foreach=True)
        self.samplers = [member_generator(s, SAMPLER_STREAM) for s in env.seeds]
        steps = max(1, cfg.buffer_size // k)  # control steps kept: K transitions each
        self.buffer = ReplayBuffer(storage=LazyTensorStorage(steps),
                                   sampler=MemberSampler(self.samplers, k),
                                   batch_size=cfg.batch_size)  # fmt: skip
        self.noise = NoiseTable(env.seeds, nu * k)
        self.warmup = [member_generator(s, WARMUP_STREAM) for s in env.seeds]
        self.steps = 0  # control steps stored
        self.explore_steps = round(cfg.explore_until * env.steps) if env.steps else None
        self.updates = 0
        self.credit = 0.0  # Adam steps owed (replay_ratio × K per control step)
        self.history: list[torch.Tensor] = []
        self.last_losses: dict[str, float] = {}
        self.prior = None  # u_LQR or the energy reference, with action_offset lqr or reference
        self.register_buffer("tau_eq", torch.zeros(nu, dtype=f64), persistent=False)  # equilibrium

    def _eps(self, shape: torch.Size) -> torch.Tensor:
        """ε [B, …] for the loss's reparametrised draws: member b's from its own generator."""
        return torch.stack([torch.randn(shape[1:], generator=g, dtype=torch.float64)
                            for g in self.loss_noise])  # fmt: skip

    def bind(self, env) -> SAC:
        """Normalise by the robot's equilibrium (and its start box, where the observation is
        (q, v))."""
        from framework.starts import observation_scale

        if self.cfg.action_offset == "reference":
            from framework.control.energy import EnergySwingUp

            self.prior = EnergySwingUp(env.robot, env.dt)
        if self.cfg.action_offset == "lqr":
            from learners.residual import LQROffset

            cfg = self.cfg
            self.prior = LQROffset(env.robot, env.dt, gain_scale=cfg.prior_gain_scale,
                                   clip=cfg.prior_clip)  # fmt: skip
        if self.cfg.action_offset == "equilibrium":
            from framework.control.linearize import equilibrium

            self.tau_eq.copy_(torch.as_tensor(equilibrium(env.robot).tau, dtype=torch.float64))
        centre, scale = observation_scale(env.robot)
        self.norm.loc.copy_(centre)
        self.norm.scale.copy_(scale)
        return self

    def _normalise(self, obs: torch.Tensor) -> torch.Tensor:
        """ObservationNorm's standard_normal map (x − loc)/scale on its public buffers."""
        return (obs - self.norm.loc) / self.norm.scale

    def _loc_scale(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc, scale = NormalParamExtractor()(self.actor_net(self._normalise(obs)))
        return loc, scale

    def _command(self, a: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """The torque of SAC's action a [..., nu]: a (+ τ_eq), or with action_offset lqr or
        reference u_ref(x) + a, within the effort limit (as the env applies it)."""
        if self.prior is None:
            u = a + self.tau_eq
        else:
            u = a + self.prior(obs)
        return torch.maximum(torch.minimum(u, self.tau_max), -self.tau_max)

    def policy(self, obs: torch.Tensor) -> torch.Tensor:
        """The mean action u_max·tanh(loc(x)) [B, …, nu] (on τ_eq or u_ref(x) with an
        action_offset): no sampling."""
        return self._command(self.u_max * torch.tanh(self._loc_scale(obs)[0]), obs)

    def export_policy(self, member: int, limit: torch.Tensor) -> MLPPolicy:
        """Member ``member``'s mean action u_max·tanh(loc(x)): the actor net's first nu outputs
        behind its ObservationNorm."""
        if self.cfg.action_offset == "reference":
            raise ConfigError("learner.action_offset", "reference", "none, equilibrium or lqr "
                              "(the energy reference has no exported form)")  # fmt: skip
        return member_policy(self.actor_net, member, self.nu, self.norm.loc, self.norm.scale,
                             self.tau_eq, self.u_max, limit, self.prior)  # fmt: skip

    def act(self, td: TensorDictBase) -> TensorDictBase:
        """a = u_max·tanh(loc + scale·n), n from each member's noise; uniform actions over
        ±u_max during the warm-up; ``action`` = a (+ u_ref(x)), ``sac_action`` = a."""
        obs = td.get("observation")
        loc, scale = self._loc_scale(obs.view(self.b, self.k, -1))
        n = self.noise.next().view(self.b, self.k, self.nu)
        if not self.exploring:
            n = torch.zeros_like(n)
        a = self.u_max * torch.tanh(loc + scale * n)
        if self.exploring and self.steps < self.cfg.warmup_steps:
            a = torch.stack([(2 * torch.rand(self.k, self.nu, generator=g, dtype=torch.float64)
                              - 1) * self.u_max for g in self.warmup])  # fmt: skip
        a = torch.maximum(torch.minimum(a, self.u_max * (1 - 1e-6)), -self.u_max * (1 - 1e-6))
        a = a.reshape(-1, self.nu)
        td.update({"action": self._command(a, obs), "sac_action": a,
                   "noise": n.reshape(-1, self.nu),
                   "state_value": torch.zeros(self.b * self.k, dtype=torch.float64),
                   "noise_std": scale.mean(-1).reshape(-1) * self.exploring})  # fmt: skip
        return td

    @property
    def exploring(self) -> bool:
        """True while the run is within ``explore_until`` (always, if the run length is unknown)."""
        return self.explore_steps is None or self.steps < self.explore_steps

    def update(self, td: TensorDictBase) -> TensorDictBase:
        """Store the transitions; after the warm-up, take the Adam steps owed (none once
        deployed: ``explore_until``)."""
        b, k = self.b, self.k
        if not self.exploring:
            td.set("td_error", torch.zeros(b * k, dtype=torch.float64))
            return td
        reward = td.get(("next", "reward")).reshape(b, k)
        failed = td.get(("next", "terminated")).reshape(b, k)
        nxt = td.get(("next", "observation")).reshape(b, k, -1)
        finite = torch.isfinite(reward) & torch.isfinite(nxt).all(-1)
        item = TensorDict({
            "observation": td.get("observation").reshape(b, k, -1),
            "action": td.get("sac_action").reshape(b, k, -1),
            ("next", "observation"): torch.where(finite[..., None], nxt, 0.0),
            ("next", "reward"): torch.where(finite, reward, 0.0),
            ("next", "terminated"): failed | ~finite, ("next", "done"): failed | ~finite,
        }, batch_size=[b, k])  # fmt: skip
        self.buffer.extend(item.unsqueeze(0))  # one item: this control step's [B, K]
        self.steps += 1
        td.set("td_error", torch.zeros(b * k, dtype=torch.float64))
        if self.steps < self.cfg.warmup_steps:
            return td
        self.credit += self.cfg.replay_ratio * k
        while self.credit >= 1.0:
            self.credit -= 1.0
            self._learn()
        return td

    def _learn(self) -> None:
        """One Adam step of every member on its own minibatch, then the soft target update."""
        batch = self.buffer.sample()
        with torch.enable_grad():  # the online loop runs under no_grad
            terms = self.loss(batch)
            # the sum over members of each member's own mean: each member's own loss
            total = sum(terms.get(key).mean(-1).sum() for key in ("loss_actor", "loss_qvalue",
                                                                   "loss_alpha"))  # fmt: skip
            self.optimizer.zero_grad(set_to_none=True)
            total.backward()
        self.optimizer.step()
        self.target.step()
        self.updates += 1
        if self.updates % self.cfg.curve_every == 0:
            self._record(batch, terms)

    def _record(self, batch: TensorDict, terms: TensorDict) -> None:
        b = self.b
        step = torch.full((b,), float(self.steps), dtype=torch.float64)
        reward = batch.get(("next", "reward")).mean(1)
        alpha = self.loss.log_alpha.detach().exp().reshape(b)
        with torch.no_grad():
            dist = self.actor.get_dist(batch.select("observation"))
            entropy = -dist.rsample_and_log_prob()[1].mean(1)
        rows = (step, reward, alpha, entropy, terms.get("loss_actor").detach().mean(1),
                terms.get("loss_qvalue").detach().mean(1))  # fmt: skip
        self.history.append(torch.stack(rows))

    def learning_curves(self) -> dict[str, torch.Tensor]:
        """Every ``curve_every`` updates (:data:`CURVES`)."""
        if not self.history:
            return {}
        rows = torch.stack(self.history)
        return {name: rows[:, i] for i, name in enumerate(CURVES)}

    def get_extra_state(self) -> dict:
        """Adam's state, the replay buffer, the counters and the generators."""
        return {
            "optimizer": copy.deepcopy(self.optimizer.state_dict()),
            "buffer": copy.deepcopy(self.buffer.state_dict()),
            "steps": self.steps, "updates": self.updates, "credit": self.credit,
            "history": torch.stack(self.history) if self.history else None,
            "generators": [[g.get_state() for g in gens] for gens in
                           (self.samplers, self.loss_noise, self.warmup)],
        }  # fmt: skip

    def set_extra_state(self, state: dict) -> None:
        """Inverse of :meth:`get_extra_state`."""
        self.optimizer.load_state_dict(state["optimizer"])
        self.buffer.load_state_dict(state["buffer"])
        self.steps, self.updates, self.credit = state["steps"], state["updates"], state["credit"]
        history = state["history"]
        self.history = [] if history is None else list(history.unbind(0))
        for gens, states in zip((self.samplers, self.loss_noise, self.warmup), state["generators"]):
            for g, s in zip(gens, states):
                g.set_state(s)

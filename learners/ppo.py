"""PPO (Schulman et al. 2017) from TorchRL's parts: the baseline every robot is compared against.

``torchrl.objectives.ClipPPOLoss`` and ``torchrl.objectives.value.GAE`` on a
``ProbabilisticActor`` (TanhNormal over ±u_max) and a ``ValueOperator``, both behind TorchRL's
``ObservationNorm`` (x − x_eq scaled by the robot's start box). Every member has its own nets
(:class:`~learners.mlp.BatchedMLP`: one set of weights per seed, evaluated as one batched product)
and learns from its own K robots (``num_envs``): the online loop hands it one transition per
robot per step; every ``rollout_steps`` steps it computes GAE over its K × T rollout and runs
``epochs`` passes of Adam over minibatches drawn per member without replacement.

Member b's exploration noise, minibatch order and entropy estimate come from its own
generators, and its loss terms are its own (the loss is the sum over members of each member's
mean), so a member does not learn from another. ``action_offset: lqr`` makes it a residual on the
robot's LQR.
"""

from __future__ import annotations

import copy

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.envs.transforms import ObservationNorm
from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from framework.learner import LEARNERS, EnvInfo, Learner
from framework.seeding import member_generator
from learners.member_tanh_normal import rsample_and_log_prob
from learners.mlp import BatchedMLP, MemberScale, member_norm
from learners.mlp_policy import MLPPolicy, member_policy
from learners.noise import NoiseTable
from learners.ppo_config import PPOConfig
from learners.residual import LQROffset

ACTOR_STREAM, CRITIC_STREAM, SAMPLER_STREAM, ENTROPY_STREAM = 21, 22, 23, 24
CURVES = ("step", "reward", "return", "scale", "loss_objective", "loss_critic")
"""Recorded per rollout: its last control step; per member its mean reward and mean GAE return
(value target), σ, and its clipped objective and value losses over the last epoch (each
minibatch's, before its Adam step, as TorchRL's PPO examples log them)."""
LOSS_KEYS = ("observation", "action", "action_log_prob", "advantage", "value_target")
"""All that ClipPPOLoss reads of a minibatch (advantage given, no value clipping)."""


@LEARNERS.register("ppo")
class PPO(Learner):
    """B independent PPO agents (TorchRL's ClipPPOLoss and GAE), each acting for K robots."""

    config_class = PPOConfig
    pools_envs = True

    def __init__(self, cfg: PPOConfig, env: EnvInfo):
        super().__init__(cfg, env)
        b, k, d, nu = env.batch_size, env.num_envs, env.obs_dim, env.action_dim
        cfg.validate(d, k * cfg.rollout_steps)
        self.b, self.k, self.nu = b, k, nu
        f64 = torch.float64
        u_max = env.action_max if cfg.u_max is None else torch.tensor(cfg.u_max, dtype=f64)
        self.register_buffer("u_max", torch.as_tensor(u_max, dtype=f64).reshape(-1).expand(nu))
        self.register_buffer("tau_max", torch.as_tensor(env.action_max, dtype=f64).reshape(-1),
                             persistent=False)  # fmt: skip
        # TorchRL's ObservationNorm: (x − loc)/scale; loc, scale set by bind() from the robot
        self.norm = ObservationNorm(loc=torch.zeros(d, dtype=f64), scale=torch.ones(d, dtype=f64),
                                    in_keys=["observation"], out_keys=["observation_norm"],
                                    standard_normal=True)  # fmt: skip
        sizes = [d, *cfg.hidden]
        outputs = 2 * nu if cfg.state_dependent_scale else nu
        actor_net = BatchedMLP(env.seeds, [*sizes, outputs], cfg.activation, ACTOR_STREAM, True)
        critic_net = BatchedMLP(env.seeds, [*sizes, 1], cfg.activation, CRITIC_STREAM, False)
        # zero last layer: loc = 0 and scale = init_std at the start (biased softplus)
        mapping = f"biased_softplus_{cfg.init_std}"
        if cfg.state_dependent_scale:
            extractor = NormalParamExtractor(scale_mapping=mapping)
        else:
            extractor = MemberScale(b, nu, mapping)
        params = TensorDictModule(
            nn.Sequential(actor_net, extractor),
            in_keys=["observation_norm"],
            out_keys=["loc", "scale"],
        )
        self.actor = ProbabilisticActor(
            TensorDictSequential(self.norm, params), in_keys=["loc", "scale"],
            distribution_class=TanhNormal,
            distribution_kwargs={"low": -self.u_max, "high": self.u_max},
            return_log_prob=True,
        )  # fmt: skip
        self.critic = TensorDictSequential(
            self.norm, ValueOperator(critic_net, in_keys=["observation_norm"])
        )
        # reduction none: each loss term per member and row [B, mb]; _learn takes its mean (what
        # reduction mean computes) and the curves their per-member means, at no extra pass. The
        # entropy bonus is _learn's: ClipPPOLoss would draw its sample from the global generator
        self.loss = ClipPPOLoss(self.actor, self.critic, clip_epsilon=cfg.clip_epsilon,
                                entropy_bonus=False, critic_coeff=cfg.critic_coef,
                                loss_critic_type="l2", normalize_advantage=False,
                                log_explained_variance=False, reduction="none")  # fmt: skip
        # GAE reads V(x) and V(x') stored as the rollout ran (act's and update's critic
        # passes, with the rollout's weights), as SB3 and CleanRL do: no critic pass of its own
        self.gae = GAE(gamma=cfg.gamma, lmbda=cfg.lmbda, value_network=None,
                       average_gae=False, time_dim=2)  # fmt: skip
        self.actor_net = actor_net  # the export reads its loc outputs
        # per step: the actor's and critic's modules without their TensorDict wrappers (a
        # tuple: not registered again, so the state_dict keeps its keys)
        self._fast = (params.module, critic_net)
        self.params = [*actor_net.parameters(), *extractor.parameters(), *critic_net.parameters()]
        # foreach: one multi-tensor kernel per Adam op over all the tensors (the single-tensor
        # loop's numbers, tested; it is torch's default only on CUDA)
        self.optimizer = torch.optim.Adam(self.params, lr=cfg.lr, foreach=True)
        self.noise = NoiseTable(env.seeds, nu * k)  # member b's draws for its K robots
        self.samplers = [member_generator(s, SAMPLER_STREAM) for s in env.seeds]
        self.entropy_noise = [member_generator(s, ENTROPY_STREAM) for s in env.seeds]
        self.buffer = self._empty_buffer(d)
        self.t = 0  # steps stored in the current rollout
        self.rollouts = 0  # rollouts learnt from so far
        self.history: list[torch.Tensor] = []  # per rollout [len(CURVES), B]
        self.steps = 0  # transitions handed to update() so far (per robot)
        explore = round(cfg.explore_until * env.steps) if env.steps else None
        self.explore_steps = explore
        self.total_rollouts = max(1, (explore or env.steps) // cfg.rollout_steps)
        self.prior: LQROffset | None = None
        self.register_buffer("tau_eq", torch.zeros(nu, dtype=f64), persistent=False)
        self.last_losses: dict[str, float] = {}

    def _empty_buffer(self, d: int) -> TensorDict:
        b, k, t, nu, f64 = self.b, self.k, self.cfg.rollout_steps, self.nu, torch.float64
        z = lambda *s, dtype=f64: torch.zeros(b, k, t, *s, dtype=dtype)  # noqa: E731
        return TensorDict({
            "observation": z(d), "action": z(nu), "state_value": z(1),
            ("next", "observation"): z(d), ("next", "reward"): z(1), ("next", "state_value"): z(1),
            ("next", "terminated"): z(1, dtype=torch.bool),
            ("next", "done"): z(1, dtype=torch.bool),
        }, batch_size=[b, k, t])  # fmt: skip

    def bind(self, env) -> PPO:
        """Normalise by the robot's start box around its equilibrium; read the LQR if asked."""
        from framework.starts import observation_scale

        centre, scale = observation_scale(env.robot)
        self.norm.loc.copy_(centre)
        self.norm.scale.copy_(scale)
        if self.cfg.action_offset == "lqr":
            self.prior = LQROffset(env.robot, env.dt, gain_scale=self.cfg.prior_gain_scale,
                                   clip=self.cfg.prior_clip)  # fmt: skip
        if self.cfg.action_offset == "equilibrium":
            from framework.control.linearize import equilibrium

            self.tau_eq.copy_(torch.as_tensor(equilibrium(env.robot).tau, dtype=torch.float64))
        return self

    def _offset(self, obs: torch.Tensor) -> torch.Tensor:
        """τ_eq (0 unless action_offset is equilibrium), or u_LQR(x) with action_offset: lqr."""
        return self.tau_eq if self.prior is None else self.prior(obs)

    def _command(self, a: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """The torque of PPO's action a [..., nu]: a + the offset, within the effort limit (as
        the env applies it: a residual's u_LQR(x) + a may pass it)."""
        u = a + self._offset(obs)
        return torch.maximum(torch.minimum(u, self.tau_max), -self.tau_max)

    def _normalise(self, obs: torch.Tensor) -> torch.Tensor:
        """ObservationNorm's standard_normal map (x − loc)/scale on its public buffers."""
        return (obs - self.norm.loc) / self.norm.scale  # its TensorDict call: ~4× as long

    def _dist(self, obs: torch.Tensor):
        td = TensorDict({"observation": obs}, batch_size=obs.shape[:-1])
        return self.actor.get_dist(td), td

    def policy(self, obs: torch.Tensor) -> torch.Tensor:
        """The mean action u_max·tanh(loc(x)) (+ u_LQR(x)) [B, …, nu], within the effort limit:
        no sampling."""
        dist, _ = self._dist(obs)
        return self._command(dist.deterministic_sample, obs)

    def export_policy(self, member: int, limit: torch.Tensor) -> MLPPolicy:
        """Member ``member``'s mean action u_max·tanh(loc(x)): the actor net's first nu outputs
        (loc) behind its ObservationNorm."""
        return member_policy(self.actor_net, member, self.nu, self.norm.loc, self.norm.scale,
                             self.tau_eq, self.u_max, limit, self.prior)  # fmt: skip

    def act(self, td: TensorDictBase) -> TensorDictBase:
        """Sample a ~ TanhNormal(loc(x), scale(x)) over ±u_max from each member's own noise;
        the mean action once exploration has ended (``explore_until``)."""
        obs = td.get("observation")
        params, critic_net = self._fast  # self.actor's and self.critic's modules, directly
        x = self._normalise(obs.view(self.b, self.k, -1))
        loc, scale = params(x)
        value = critic_net(x)
        n = self.noise.next().view(self.b, self.k, self.nu)
        if not self.exploring:
            n = torch.zeros_like(n)
        a = self.u_max * torch.tanh(loc + scale * n)
        a = torch.maximum(torch.minimum(a, self.u_max * (1 - 1e-6)), -self.u_max * (1 - 1e-6))
        td.update({
            "action": self._command(a.reshape(-1, self.nu), obs),
            "ppo_action": a.reshape(-1, self.nu),
            "state_value": value.reshape(-1),
            "noise": n.reshape(-1, self.nu),
            "noise_std": scale.mean(-1).reshape(-1) * self.exploring,
        })  # fmt: skip
        return td

    @property
    def exploring(self) -> bool:
        """True while the run is within ``explore_until`` (always, if the run length is unknown)."""
        return self.explore_steps is None or self.steps < self.explore_steps

    def update(self, td: TensorDictBase) -> TensorDictBase:
        """Store the transition; after ``rollout_steps`` steps, learn from the rollout."""
        b, k, t = self.b, self.k, self.t
        reward = td.get(("next", "reward")).reshape(-1)
        finite = torch.isfinite(reward)
        failed = td.get(("next", "terminated")).reshape(-1)
        truncated = td.get(("next", "truncated"), None)  # a time limit: GAE's trace ends there
        done = failed if truncated is None else failed | truncated.reshape(-1)
        nxt = td.get(("next", "observation"))
        x_next = nxt.view(b, k, -1)
        with torch.no_grad():
            v_next = self._fast[1](self._normalise(x_next))
        v_next = v_next.reshape(-1)
        delta = reward + self.cfg.gamma * v_next * (~failed) - td.get("state_value")
        td.set("td_error", torch.where(finite, delta, torch.nan))
        if not self.exploring:  # deployed: the mean action, nothing more to learn
            return td
        self.steps += 1
        for key, v in (("observation", td.get("observation")), ("action", td.get("ppo_action")),
                       ("state_value", td.get("state_value")), (("next", "observation"), nxt),
                       # V(x') of a diverged robot (NaN x') is masked by its termination in GAE
                       (("next", "state_value"), torch.where(torch.isfinite(v_next), v_next, 0.0)),
                       (("next", "reward"), torch.where(finite, reward, 0.0)),
                       (("next", "terminated"), failed), (("next", "done"), done)):  # fmt: skip
            row = self.buffer.get(key)[:, :, t]  # step t of the rollout, in place
            row.copy_(v.view(row.shape))
        self.t += 1
        if self.t == self.cfg.rollout_steps:
            self._learn()
            self.t = 0
        return td

    def _learn(self) -> None:
        """The rollout's log-probabilities and advantages, then the PPO epochs."""
        cfg, b = self.cfg, self.b
        if cfg.anneal_lr:  # lr0 · (1 − i/N) for rollout i of the run's N
            frac = max(0.0, 1.0 - self.rollouts / self.total_rollouts)
            for group in self.optimizer.param_groups:
                group["lr"] = cfg.lr * frac
        self.rollouts += 1
        data = self._learning_batch()
        flat = data.view(b, -1)  # [B, K·T]
        n, mb = flat.shape[1], cfg.minibatch_size
        last: dict[str, torch.Tensor] = {}  # the last minibatch's loss terms
        curve = torch.zeros(2, b, dtype=torch.float64)  # the last epoch's per-member losses
        # member b's rows of a column [B, n, …] are rows b·n … b·n + n − 1 of it flattened
        offsets = torch.arange(b)[:, None] * n
        columns = [(k, flat.get(k).flatten(0, 1)) for k in LOSS_KEYS]
        for epoch in range(cfg.epochs):
            order = torch.stack([torch.randperm(n, generator=g) for g in self.samplers])
            if cfg.entropy_coef > 0:  # the entropy estimate's ε [B, n, nu], member b's its own
                eps = torch.stack([torch.randn(n, self.nu, generator=g, dtype=torch.float64)
                                   for g in self.entropy_noise])  # fmt: skip
            for start in range(0, n - mb + 1, mb):
                idx = (order[:, start : start + mb] + offsets).view(-1)
                batch = TensorDict({k: v.index_select(0, idx).view(b, mb, *v.shape[1:])
                                    for k, v in columns}, batch_size=[b, mb])  # fmt: skip
                with torch.enable_grad():  # the online loop runs under no_grad
                    terms = {k: v for k, v in self.loss(batch).items() if k.startswith("loss_")}
                    if cfg.entropy_coef > 0:
                        entropy = self._entropy_estimate(batch, eps[:, start : start + mb])
                        terms["loss_entropy"] = -cfg.entropy_coef * entropy
                    means = {k: v.mean() for k, v in terms.items()}  # [B, mb] → its mean
                    total = sum(means.values())
                    self.optimizer.zero_grad(set_to_none=True)
                    (total * b).backward()  # the mean over B members: each member's own mean
                self._clip_per_member()
                self.optimizer.step()
                last = means
                if epoch == cfg.epochs - 1:
                    curve[0] += terms["loss_objective"].detach().mean(1)
                    curve[1] += terms["loss_critic"].detach().mean(1)
        self.last_losses = {k: float(v) for k, v in last.items()}
        self._record(data, curve / (n // mb))

    def _learning_batch(self) -> TensorDict:
        """The rollout [B, K, T] with what ClipPPOLoss reads: log π_old(a|x) of its actions (one
        pass of the rollout's weights, TorchRL's TanhNormal), GAE's advantage (standardised per
        member) and value target."""
        data = self.buffer.clone()
        with torch.no_grad():
            dist = self.actor.get_dist(data.select("observation"))
            data["action_log_prob"] = dist.log_prob(data["action"])
            self.gae(data)
        adv = data["advantage"].view(self.b, -1)
        adv = (adv - adv.mean(1, keepdim=True)) / (adv.std(1, keepdim=True) + 1e-8)
        data["advantage"] = adv.view(data["advantage"].shape)
        return data

    def _entropy_estimate(self, batch: TensorDict, eps: torch.Tensor) -> torch.Tensor:
        """−log π(ã|x) [B, mb] at ã = u_max·tanh(loc + scale·ε) for given ε [B, mb, nu]: the
        pathwise one-sample estimate of ClipPPOLoss (TanhNormal.rsample_and_log_prob), whose ε
        would come from the global generator."""
        return -rsample_and_log_prob(self.actor.get_dist(batch), eps)[1]

    def _record(self, data: TensorDict, losses: torch.Tensor) -> None:
        """Append this rollout's row of :data:`CURVES`."""
        b = self.b
        step = torch.full((b,), float(self.rollouts * self.cfg.rollout_steps), dtype=torch.float64)
        reward = data["next", "reward"].view(b, -1).mean(1)
        ret = data["value_target"].view(b, -1).mean(1)
        scale = self.actor.get_dist(data[:, :1, :1].select("observation").copy()).scale
        self.history.append(torch.stack((step, reward, ret, scale.reshape(b, -1).mean(1), *losses)))

    def learning_curves(self) -> dict[str, torch.Tensor]:
        """Per rollout (:data:`CURVES`): reward, GAE return, σ and the two PPO losses."""
        if not self.history:
            return {}
        rows = torch.stack(self.history)  # [U, len(CURVES), B]
        return {name: rows[:, i] for i, name in enumerate(CURVES)}

    def _clip_per_member(self) -> None:
        """Scale each member's gradient to norm ≤ max_grad_norm (members do not share a bound)."""
        clip = self.cfg.max_grad_norm
        if not clip:
            return
        grads = [p.grad for p in self.params if p.grad is not None]
        norm = member_norm(grads)
        scale = (clip / norm.clamp_min(1e-12)).clamp(max=1.0)
        for g in grads:
            g.mul_(scale.view(-1, *([1] * (g.dim() - 1))))

    def _store_values(self) -> None:
        """V(x) and V(x') of the whole rollout buffer into it, as act and update store them."""
        keys = (("observation", "state_value"), (("next", "observation"), ("next", "state_value")))
        with torch.no_grad():
            for x, value in keys:
                v = self._fast[1](self._normalise(self.buffer.get(x)))
                self.buffer.set(value, torch.where(torch.isfinite(v), v, 0.0))

    def get_extra_state(self) -> dict:
        """Adam's state, the rollout so far and the generators: a resumed run repeats exactly."""
        return {
            "optimizer": copy.deepcopy(self.optimizer.state_dict()),
            "buffer": self.buffer.to_dict(), "t": self.t, "rollouts": self.rollouts,
            "steps": self.steps,
            "history": torch.stack(self.history) if self.history else None,
            "samplers": [g.get_state() for g in self.samplers],
            "entropy_noise": [g.get_state() for g in self.entropy_noise],
        }  # fmt: skip

    def set_extra_state(self, state: dict) -> None:
        """Inverse of :meth:`get_extra_state`."""
        self.optimizer.load_state_dict(state["optimizer"])
        self.buffer.update(TensorDict(state["buffer"], batch_size=self.buffer.batch_size))
        if "state_value" not in state["buffer"]:  # saved before GAE read the stored values
            self._store_values()
        self.t = state["t"]
        self.rollouts = state.get("rollouts", 0)
        self.steps = state.get("steps", 0)
        history = state.get("history")
        self.history = [] if history is None else list(history.unbind(0))
        for g, s in zip(self.samplers, state["samplers"]):
            g.set_state(s)
        for g, s in zip(self.entropy_noise, state.get("entropy_noise", [])):  # [] before it
            g.set_state(s)

"""The bench's learner rows: µs per env-step of pinrl's MLP learners against plain torch.

pinrl's side: the learner's ``act`` and ``update`` only (the env's transition timed apart and
left out), over a loop driven as the trainer drives it, B members × K robots. The plain torch
side: ``nn.Sequential`` nets of the same widths, float64, doing the same passes over the same
number of rows with a plain optimizer, written as a newcomer would:

- MLP actor-critic, per step: the critic at x and x', the actor at x, one backward through a
  TD loss and the actor's, one SGD step;
- PPO, per step: the actor and critic forward without gradients; per rollout of T steps:
  ``epochs`` × (K·T / minibatch) passes of forward, backward and Adam over B × minibatch rows;
- SAC, per step: the actor forward at x; ``replay_ratio`` × K updates, each over B × batch
  rows: a reparametrised tanh-Gaussian draw at x and x', two Q-nets at (x, a), (x, ã) and
  two target Q-nets at (x', ã'), one backward through the Q, actor and α losses, Adam, and
  the soft update of the target nets.

One net over all B·K rows does the same arithmetic as B nets over K rows each, so the plain
side is a lower bound of the work: the ratio is pinrl's overhead over the arithmetic.
"""

from __future__ import annotations

import time

import torch
from tensordict import TensorDict
from torch import nn

from framework.config import compose_train_config
from framework.trainer import build


def learner_us(overrides: list[str], steps: int) -> tuple[float, object, int]:
    """pinrl's act + update µs per env-step for ``overrides``, the config and the observation's
    size."""
    cfg = compose_train_config(["log.progress=false", "log.members=0", *overrides])
    env, learner = build(cfg)
    n = cfg.num_seeds * cfg.num_envs
    q, v = env.q_init.clone(), env.v_init.clone()
    td = TensorDict({}, batch_size=[n])
    spent = 0.0
    with torch.no_grad():
        for _ in range(steps):
            td.set("observation", env.robot.observation(q, v))
            t0 = time.perf_counter()
            learner.act(td)
            spent += time.perf_counter() - t0
            q2, v2, reward, failed = env.transition(q, v, td["action"])
            td.set(("next", "observation"), env.robot.observation(q2, v2))
            td.set(("next", "reward"), reward)
            td.set(("next", "terminated"), failed)
            if env.sensor_names:
                td.set("sensors", env.last_sensors)
            t0 = time.perf_counter()
            learner.update(td)
            spent += time.perf_counter() - t0
            q, v = env.reinit(q2, v2, failed)
    return spent / (steps * n) * 1e6, cfg, env.obs_dim


def mlp(sizes: list[int], activation: type[nn.Module] = nn.Tanh) -> nn.Sequential:
    """A plain MLP of these widths (tanh by default), float64."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b, dtype=torch.float64))
        if i < len(sizes) - 2:
            layers.append(activation())
    return nn.Sequential(*layers)


def plain_actor_critic_us(d: int, hidden: list[int], nu: int, rows: int, steps: int) -> float:
    """Plain torch µs per env-step of one actor-critic step over ``rows`` robots."""
    critic, actor = mlp([d, *hidden, 1]), mlp([d, *hidden, nu])
    opt = torch.optim.SGD([*critic.parameters(), *actor.parameters()], lr=1e-4)
    x, x2 = torch.randn(rows, d, dtype=torch.float64), torch.randn(rows, d, dtype=torch.float64)
    r, noise = torch.randn(rows, 1, dtype=torch.float64), torch.randn(rows, nu, dtype=torch.float64)
    t0 = time.perf_counter()
    for _ in range(steps):
        delta = r + 0.9 * critic(x2) - critic(x)
        loss = delta.square().mean() - (delta.detach() * (actor(x) * noise).sum(-1)).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return (time.perf_counter() - t0) / (steps * rows) * 1e6


def plain_ppo_us(d: int, hidden: list[int], nu: int, members: int, k: int, cfg) -> float:
    """Plain torch µs per env-step of PPO: T forward steps, then the epochs of minibatches."""
    lc = cfg
    actor, critic = mlp([d, *hidden, 2 * nu]), mlp([d, *hidden, 1])
    opt = torch.optim.Adam([*actor.parameters(), *critic.parameters()], lr=1e-3)
    rows, t = members * k, lc.rollout_steps
    x = torch.randn(rows, d, dtype=torch.float64)
    batch = torch.randn(members * lc.minibatch_size, d, dtype=torch.float64)
    target = torch.randn(len(batch), 1, dtype=torch.float64)
    passes = lc.epochs * max(1, k * t // lc.minibatch_size)
    t0 = time.perf_counter()
    with torch.no_grad():
        for _ in range(t):
            actor(x), critic(x)
    for _ in range(passes):
        loss = (critic(batch) - target).square().mean() + actor(batch).square().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return (time.perf_counter() - t0) / (t * rows) * 1e6


def plain_sac_us(d: int, hidden: list[int], nu: int, members: int, k: int, cfg,
                 steps: int) -> float:  # fmt: skip
    """Plain torch µs per env-step of SAC: the actor at x, then replay_ratio·K updates."""
    lc = cfg
    act = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU, "silu": nn.SiLU,
           "softplus": nn.Softplus}[lc.activation]  # fmt: skip
    actor = mlp([d, *hidden, 2 * nu], act)
    qs = [mlp([d + nu, *hidden, 1], act) for _ in range(2)]
    targets = [mlp([d + nu, *hidden, 1], act) for _ in range(2)]
    log_alpha = torch.zeros(members, 1, dtype=torch.float64, requires_grad=True)
    params = [*actor.parameters(), *(p for q in qs for p in q.parameters()), log_alpha]
    opt = torch.optim.Adam(params, lr=1e-3)
    rows, n = members * k, members * lc.batch_size
    f64 = torch.float64
    x, x_step = torch.randn(n, d, dtype=f64), torch.randn(rows, d, dtype=f64)
    x2, a = torch.randn(n, d, dtype=f64), torch.rand(n, nu, dtype=f64)
    r = torch.randn(n, 1, dtype=f64)

    def draw(obs):
        loc, log_scale = actor(obs).chunk(2, -1)
        scale = nn.functional.softplus(log_scale)
        pre = loc + scale * torch.randn_like(loc)
        log_p = torch.distributions.Normal(loc, scale).log_prob(pre)
        return torch.tanh(pre), (log_p - torch.log1p(-torch.tanh(pre).square() + 1e-6)).sum(-1)

    updates = max(1, round(lc.replay_ratio * k))
    t0 = time.perf_counter()
    for _ in range(steps):
        with torch.no_grad():
            actor(x_step)
        for _ in range(updates):
            alpha = log_alpha.detach().exp().repeat_interleave(lc.batch_size, 0)
            with torch.no_grad():
                a2, lp2 = draw(x2)
                q2 = torch.min(*(t(torch.cat((x2, a2), -1)) for t in targets))
                y = r + 0.99 * (q2 - alpha * lp2[:, None])
            loss_q = sum((q(torch.cat((x, a), -1)) - y).square().mean() for q in qs)
            a_new, lp = draw(x)
            q_new = torch.min(*(q(torch.cat((x, a_new), -1)) for q in qs))
            loss_pi = (alpha * lp[:, None] - q_new).mean()
            loss_alpha = -(log_alpha.repeat_interleave(lc.batch_size, 0)
                           * (lp[:, None] + 1.0).detach()).mean()  # fmt: skip
            opt.zero_grad()
            (loss_q + loss_pi + loss_alpha).backward()
            opt.step()
            with torch.no_grad():
                for t, q in zip(targets, qs):
                    for pt, p in zip(t.parameters(), q.parameters()):
                        pt.lerp_(p, lc.tau)
    return (time.perf_counter() - t0) / (steps * rows) * 1e6


def learner_rows(repeat: int, steps: int = 128) -> list[dict]:
    """MLP actor-critic (pendulum_mlp), PPO (pendulum_ppo) and SAC (pendulum_swingup) at
    B = 20 × K, best of ``repeat``."""
    out = []
    for preset in ("pendulum_mlp", "pendulum_ppo", "pendulum_swingup"):
        overrides = [f"experiment={preset}", "num_seeds=20"]
        if preset == "pendulum_swingup":  # updates from the first step: the warm-up is not timed
            overrides.append("learner.warmup_steps=1")
        ours, cfg, d = min((learner_us(overrides, steps) for _ in range(repeat)),
                           key=lambda x: x[0])  # fmt: skip
        lc, b, k = cfg.learner, cfg.num_seeds, cfg.num_envs
        nu = 1  # the pendulum's u
        if lc.name == "ppo":
            plain = min(plain_ppo_us(d, list(lc.hidden), nu, b, k, lc) for _ in range(repeat))
        elif lc.name == "sac":
            plain = min(plain_sac_us(d, list(lc.hidden), nu, b, k, lc, steps)
                        for _ in range(repeat))  # fmt: skip
        else:
            plain = min(plain_actor_critic_us(d, list(lc.hidden), nu, b * k, steps)
                        for _ in range(repeat))  # fmt: skip
        out.append({"preset": preset, "learner": lc.name, "members": b, "robots": k,
                    "pinrl_us": ours, "plain_us": plain, "ratio": ours / plain})  # fmt: skip
    return out

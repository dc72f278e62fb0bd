"""The paper's online loop: act, simulate one control period, learn; every step, all B at once.

The loop calls the env's transition directly (the same code as ``PinocchioEnv._step``)
rather than ``EnvBase.step``, whose per-call checks cost ~50 µs; one TensorDict of batch
size [B] is reused across steps. No Python loop runs over batch members.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import torch
from tensordict import TensorDict
from tqdm import tqdm

from framework.config import TrainConfig
from framework.diagnostics import TDMoments
from framework.env import PinocchioEnv
from framework.learner import EnvInfo, Learner, make_learner
from framework.robot import make_robot


@dataclass
class RunResult:
    """Everything a run produced, before it is written to disk."""

    cfg: TrainConfig
    env: PinocchioEnv
    learner: Learner
    log: torch.Tensor
    """[steps, M, columns] per-step record of members 0…M−1 (columns: :func:`log_columns`)."""
    failures: torch.Tensor
    """[B] number of failures per member."""
    failure_steps: list[list[int]]
    """Per member, the control steps k whose next state x_{k+1} failed."""
    final_value: torch.Tensor
    """[B] mean V̂ over the last 5 s."""
    stats: torch.Tensor | None
    """[S, 5, 3] quantiles (STAT_QUANTILES) over members of STAT_SIGNALS every ``stats_every``
    steps; None for a single member."""
    wall_time: float
    """Seconds spent in the loop (imports and set-up excluded)."""
    q: torch.Tensor
    v: torch.Tensor
    td_moments: TDMoments | None = None
    """Second moments of (φ(x), φ(x')) of visited transitions, if ``log.td_gram_every`` > 0."""

    def last_failure_time(self) -> list[float | None]:
        """Per member, the time of its last failure in s (None if it never failed)."""
        return [(s[-1] + 1) * self.env.dt if s else None for s in self.failure_steps]

    def success(self) -> list[bool]:
        """Per member: no failure in the last half of sim_time."""
        half = self.cfg.sim_time / 2
        return [t is None or t < half for t in self.last_failure_time()]


STAT_SIGNALS = ("value", "abs_q", "u", "td_error", "noise_std")
"""Signals whose quantiles over members are recorded: V̂, ‖q‖, u (‖u‖ if several joints), δ, σ."""
STAT_QUANTILES = (0.1, 0.5, 0.9)


def stat_signals(td: TensorDict) -> torch.Tensor:
    """[5, B]: V̂, ‖q‖ (|x| for the pendulum), u (‖u‖ if several joints), δ, σ of each member."""
    u = td["action"]
    return torch.stack(
        (
            td["state_value"],
            td["q"].norm(dim=-1),
            u[:, 0] if u.shape[-1] == 1 else u.norm(dim=-1),
            td["td_error"],
            td["noise_std"],
        )
    )


def log_columns(env: PinocchioEnv) -> list[str]:
    """Names of the per-step record's columns."""
    robot = env.robot
    return [
        *robot.state_names(),
        *robot.action_names(),
        "value",
        "td_error",
        "noise_std",
        "failure",
    ]


def build(cfg: TrainConfig) -> tuple[PinocchioEnv, Learner]:
    """The env and learner a config describes."""
    b = cfg.num_seeds
    robot = make_robot(cfg.robot)
    env = PinocchioEnv(
        robot, b, cfg.env.dt, cfg.env.integrator, cfg.env.substeps, cfg.env.parallel_threshold
    )
    info = EnvInfo(
        batch_size=b,
        obs_dim=env.obs_dim,
        action_dim=env.nv,
        action_max=env.tau_max,
        reinit_observation=robot.observation(env.q_reinit, env.v_reinit),
        dt=env.dt,
        seeds=[cfg.seed + i for i in range(b)],
    )
    return env, make_learner(cfg.learner, info)


def train(cfg: TrainConfig) -> RunResult:
    """Run ``cfg.steps`` control steps of online learning; nothing is written here."""
    torch.manual_seed(cfg.seed)
    env, learner = build(cfg)
    b, steps, robot = cfg.num_seeds, cfg.steps, env.robot
    m = min(b, cfg.log.members)
    log = torch.zeros(steps, m, len(log_columns(env)), dtype=torch.float64)
    failures = torch.zeros(b, dtype=torch.long)
    failure_steps: list[list[int]] = [[] for _ in range(b)]
    window_start = max(0, steps - round(5.0 / env.dt))
    value_sum = torch.zeros(b, dtype=torch.float64)
    every = cfg.log.stats_every
    stats = torch.zeros(steps // every, 5, 3, dtype=torch.float64) if b > 1 else None
    quantiles = torch.tensor(STAT_QUANTILES, dtype=torch.float64)
    gram_every, moments = cfg.log.td_gram_every, None
    gamma = getattr(cfg.learner, "gamma", None)

    q, v = env.q_init.clone(), env.v_init.clone()
    obs = robot.observation(q, v)
    td = TensorDict({}, batch_size=[b])
    t0 = time.perf_counter()
    with torch.no_grad():
        for k in tqdm(range(steps), disable=not cfg.log.progress, mininterval=0.5, unit="step"):
            td.set("observation", obs)
            if stats is not None:
                td.set("q", q)
            learner.act(td)
            q, v, reward, failed = env.transition(q, v, td["action"])
            obs = robot.observation(q, v)
            td.set(("next", "observation"), obs)
            td.set(("next", "reward"), reward)
            td.set(("next", "terminated"), failed)
            learner.update(td)

            value = td["state_value"]
            if m:
                row = (td["observation"], td["action"], value[:, None], td["td_error"][:, None],
                       td["noise_std"][:, None], failed[:, None])  # fmt: skip
                torch.cat(row if m == b else [x[:m] for x in row], dim=1, out=log[k])
            if gram_every and k % gram_every == 0 and "td_direction" in td.keys():
                phi = td["features"]
                moments = moments or TDMoments.zeros(b, phi.shape[1])
                moments.add(phi, (phi - td["td_direction"]) / gamma)  # φ' from ψ = φ − γφ'
            if k >= window_start:
                value_sum += value
            if stats is not None and k % every == 0 and k // every < len(stats):
                stats[k // every] = torch.quantile(stat_signals(td), quantiles, dim=1).T
            if failed.any():
                failures += failed
                for i in failed.nonzero().flatten().tolist():
                    failure_steps[i].append(k)
                q, v = env.reinit(q, v, failed)
                obs = robot.observation(q, v)
    wall = time.perf_counter() - t0
    return RunResult(
        cfg=cfg,
        env=env,
        learner=learner,
        log=log,
        failures=failures,
        failure_steps=failure_steps,
        final_value=value_sum / (steps - window_start),
        stats=stats,
        td_moments=moments,
        wall_time=wall,
        q=q,
        v=v,
    )

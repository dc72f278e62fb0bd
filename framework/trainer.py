"""The paper's online loop: act, simulate one control period, learn; every step, all B at once.

The loop calls the env's transition directly (the same code as ``PinocchioEnv._step``)
rather than ``EnvBase.step``, whose per-call checks cost ~50 µs; one TensorDict of batch
size [B] is reused across steps. No Python loop runs over batch members.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from tqdm import tqdm

from framework.commands import observed
from framework.config import TrainConfig
from framework.diagnostics import TDMoments
from framework.env import PinocchioEnv
from framework.evaluation_starts import check_evaluation_size, test_starts
from framework.learner import EnvInfo, Learner, make_learner
from framework.plant_dynamics import check_plant, training_plants
from framework.pushes import Pushes
from framework.record import LOG_NAME, STATS_NAME, open_record, sync
from framework.robot import make_robot
from framework.run_result import (
    STAT_QUANTILES,
    STAT_SIGNALS,
    RunResult,
    log_columns,
    row_quantiles,
    stat_signals,
)
from framework.stages import StageTimer
from framework.starts import StartDistribution, equilibrium_state, observation_scale
from framework.step_log import StepLog

CHECKPOINT_FORMAT = 2
"""Version of the checkpoint layout; a checkpoint of another version is refused (2: the
per-step log and the stats are no longer inside it, :mod:`framework.record`)."""


def episode_seconds(cfg: TrainConfig, robot) -> float | None:
    """The time limit after which a robot starts again: ``starts.every``, else the task's."""
    return cfg.starts.every if cfg.starts.every is not None else robot.episode_seconds


def build(cfg: TrainConfig) -> tuple[PinocchioEnv, Learner]:
    """The env and learner a config describes."""
    b, k = cfg.num_seeds, cfg.num_envs
    robot = make_robot(cfg.robot)
    e = cfg.env
    seeds = [cfg.seed + i for i in range(b)]
    starts = StartDistribution(cfg.starts, robot, seeds, k)
    pushes = Pushes(
        cfg.pushes,
        robot.model,
        seeds,
        e.dt,
        k,
        q_eq=equilibrium_state(robot)[0].numpy() if cfg.pushes.at else None,
    )
    if cfg.eval.enabled:  # a box that does not fit the robot or an evaluation too large stops
        # here, before training (pinrl-train also checks the horizon, control/horizon.py)
        check_evaluation_size(cfg.eval, robot, b + 1)
        test_starts(cfg.eval, robot)
        check_plant(cfg.eval.perturb, "eval.perturb", robot, e.dt)
    plants = training_plants(cfg.robot.randomize, robot, seeds, k, e.dt)
    env = PinocchioEnv(
        robot, b * k, e.dt, e.integrator, e.substeps, e.parallel_threshold, e.max_acceleration,
        starts, pushes, plants,
    )  # fmt: skip
    info = EnvInfo(
        batch_size=b,
        obs_dim=env.obs_dim,
        action_dim=env.nu,
        action_max=env.tau_max,
        reinit_observation=observed(robot, env.q_reinit, env.v_reinit),
        dt=env.dt,
        seeds=seeds,
        num_envs=k,
        steps=round(cfg.sim_time / e.dt),
    )
    info.obs_centre, info.obs_scale = observation_scale(robot)
    learner = make_learner(cfg.learner, info)
    learner.bind(env)  # e.g. the LQR linearises env.robot at env.dt
    return env, learner


@dataclass
class LoopState:
    """What the loop carries from step to step; a checkpoint holds exactly this and the learner
    (the per-step log and the stats are streamed to their files, :mod:`framework.record`)."""

    step: int
    """Next control step to run (also the number of the record's rows written)."""
    q: torch.Tensor
    v: torch.Tensor
    failures: torch.Tensor
    diverged: torch.Tensor
    """[B] number of diverged transitions per member (NaN/inf or acceleration over the bound)."""
    failure_steps: list[list[int]]
    value_sum: torch.Tensor
    moments: TDMoments | None
    wall_time: float
    task_error_sum: torch.Tensor | None = None
    """[B] sum of the robot's task error over the last 5 s (robots with :meth:`task_error`)."""
    age: torch.Tensor | None = None
    """[B·K] control steps since each robot's start (tasks with an ``episode_seconds``)."""
    contact_unconverged: torch.Tensor | None = None
    """[B] contact solves per member that stopped short of the tolerance (contact robots)."""

    @classmethod
    def initial(cls, cfg: TrainConfig, env: PinocchioEnv) -> LoopState:
        """The state before step 0."""
        b = cfg.num_seeds
        q, v = env.starts.initial()
        if env.commands is not None:  # each robot's first command
            env.commands.restart()
        return cls(
            step=0,
            q=q,
            v=v,
            failures=torch.zeros(b, dtype=torch.long),
            diverged=torch.zeros(b, dtype=torch.long),
            failure_steps=[[] for _ in range(b)],
            value_sum=torch.zeros(b, dtype=torch.float64),
            moments=None,
            wall_time=0.0,
            task_error_sum=(
                None
                if env.task_error(env.q_init, env.v_init) is None
                else torch.zeros(b, dtype=torch.float64)
            ),
            age=None
            if episode_seconds(cfg, env.robot) is None
            else torch.zeros(len(q), dtype=torch.long),
            contact_unconverged=None
            if env.solver_misses() is None
            else torch.zeros(b, dtype=torch.long),
        )

    def to_dict(self) -> dict:
        """Plain tensors, lists and numbers (loadable with ``torch.load(weights_only=True)``)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["moments"] = None if self.moments is None else dataclasses.asdict(self.moments)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> LoopState:
        """Inverse of :meth:`to_dict`."""
        d = dict(d)
        d["moments"] = None if d["moments"] is None else TDMoments(**d["moments"])
        return cls(**d)


def record_shapes(cfg: TrainConfig, env: PinocchioEnv) -> tuple[tuple, tuple | None]:
    """Shapes of the per-step log [steps, m, columns] (robot 0 of members 0 … m − 1) and of
    the stats [steps // stats_every, 5, 3] (None for a single member)."""
    b, steps, every = cfg.num_seeds, cfg.steps, cfg.log.stats_every
    log = (steps, min(b, cfg.log.members), len(log_columns(env)))
    return log, ((steps // every, len(STAT_SIGNALS), len(STAT_QUANTILES)) if b > 1 else None)


def train(
    cfg: TrainConfig,
    resume: dict | None = None,
    on_checkpoint: Callable[[dict], None] | None = None,
    monitor=None,
    timer: StageTimer | None = None,
    record_dir: Path | None = None,
) -> RunResult:
    """Run the control steps of ``cfg`` (from a checkpoint if ``resume`` is one).

    ``record_dir``: where the per-step log and the stats are streamed (metrics.npy and
    stats.npy, :mod:`framework.record`; on resume, the run's own); None: in memory, and
    nothing is written. ``timer`` (optional) gets the loop's wall time per stage
    (:data:`framework.stages.STAGES`).

    Every ``cfg.checkpoint_every`` steps, ``on_checkpoint`` gets :func:`checkpoint` of the run;
    every ``monitor.every`` steps a :class:`framework.ecosystem.monitor.Monitor` records the
    signals.
    """
    torch.manual_seed(cfg.seed)
    env, learner = build(cfg)
    if resume is None:
        state = LoopState.initial(cfg, env)
    else:
        learner.load_state_dict(resume["learner"])
        state = LoopState.from_dict(resume["state"])
        torch.set_rng_state(resume["torch_rng_state"])
        env.starts.load_state_dict(resume["starts"])
        env.pushes.load_state_dict(resume["pushes"])
        if env.plants is not None:
            env.plants.load_state_dict(resume["plants"])
        if env.commands is not None:
            env.commands.load_state_dict(resume["commands"])
    log_shape, stats_shape = record_shapes(cfg, env)
    path = (lambda name: None) if record_dir is None else (lambda name: Path(record_dir) / name)
    records = [open_record(path(LOG_NAME), log_shape, resume is not None)]
    if stats_shape is not None:
        records.append(open_record(path(STATS_NAME), stats_shape, resume is not None))
    log, stats = torch.from_numpy(records[0]), None
    if stats_shape is not None:
        stats = torch.from_numpy(records[1])
    _loop(cfg, env, learner, state, records, on_checkpoint, monitor, timer)
    window = min(cfg.steps, round(5.0 / env.dt))
    return RunResult(
        cfg=cfg,
        env=env,
        learner=learner,
        log=log,
        failures=state.failures,
        failure_steps=state.failure_steps,
        final_value=state.value_sum / window,
        final_task_error=None if state.task_error_sum is None else state.task_error_sum / window,
        stats=stats,
        td_moments=state.moments,
        wall_time=state.wall_time,
        q=state.q,
        v=state.v,
        diverged=state.diverged,
        contact_unconverged=state.contact_unconverged,
        final_checkpoint=checkpoint(cfg, env, learner, state),
    )


def checkpoint(cfg: TrainConfig, env: PinocchioEnv, learner: Learner, state: LoopState) -> dict:
    """A checkpoint: loop state, learner weights and noise state, the start and push
    generators, config, torch RNG state."""
    return {
        "format": CHECKPOINT_FORMAT,
        "step": state.step,
        "state": state.to_dict(),
        "learner": learner.state_dict(),
        "starts": env.starts.state_dict(),
        "pushes": env.pushes.state_dict(),
        "plants": None if env.plants is None else env.plants.state_dict(),
        "commands": None if env.commands is None else env.commands.state_dict(),
        "config": OmegaConf.to_yaml(OmegaConf.structured(cfg)),
        "torch_rng_state": torch.get_rng_state(),
    }


def per_member(x: torch.Tensor, k: int, reduce: str = "sum") -> torch.Tensor:
    """[B·K] → [B]: the sum (or mean) over each member's K robots; K = 1: x itself."""
    if k == 1:
        return x
    x = x.view(-1, k)
    return x.sum(1) if reduce == "sum" else x.mean(1)


def _loop(cfg, env, learner, state: LoopState, records: list[np.ndarray], on_checkpoint,
          monitor=None, timer=None) -> None:  # fmt: skip
    """Steps ``state.step`` … ``cfg.steps − 1``, updating ``state`` and the ``records`` (the
    per-step log, then the stats if there are several members) in place."""
    b, steps, robot, pushes = cfg.num_seeds, cfg.steps, env.robot, env.pushes
    k_envs, n = cfg.num_envs, cfg.num_seeds * cfg.num_envs
    step_log = StepLog(records[0], n, k_envs)  # written in place
    stats = torch.from_numpy(records[1]) if len(records) > 1 else None
    failures = state.failures.numpy()
    window_start = max(0, steps - round(5.0 / env.dt))
    every = cfg.log.stats_every
    quantiles = torch.tensor(STAT_QUANTILES, dtype=torch.float64)
    gram_every, gamma = cfg.log.td_gram_every, learner.gamma
    learner.wants_td_direction = bool(gram_every and gamma)
    ckpt_every = cfg.checkpoint_every
    nan = torch.tensor(float("nan"), dtype=torch.float64)
    calm = torch.zeros(n, dtype=torch.bool)  # no robot diverged (logged; never written)
    q, v = state.q, state.v
    episode = None if state.age is None else max(1, round(episode_seconds(cfg, robot) / env.dt))
    restart_until = steps if cfg.starts.every is None else round(cfg.starts.every_until * steps)
    push_until = round(cfg.pushes.until * steps)
    obs = env.observe(q, v)
    td = TensorDict({}, batch_size=[n])
    nxt = TensorDict({}, batch_size=[n])  # td["next"], set key by key (a nested set costs ~3×)
    td.set("next", nxt)
    bar = tqdm(  # counts env-steps: a control step of all n = B·K robots is n of them
        total=steps, initial=state.step, disable=not cfg.log.progress, mininterval=0.5,
        unit=" env-steps", unit_scale=n,
    )  # fmt: skip
    lap = None if timer is None else timer.lap
    t0 = time.perf_counter()
    if timer is not None:
        timer.start()
    with torch.inference_mode() if learner.without_autograd else torch.no_grad():
        for k in range(state.step, steps):
            td.set("observation", obs)
            if stats is not None:
                td.set("q", q)
            learner.act(td)
            action = td["action"]
            if lap:
                lap("learner")
            if pushes.active:
                push = pushes.next()  # logged in this step's row (framework/pushes.py)
                if k >= push_until:  # pushes.until: drawn (the stream stays), not applied
                    push = torch.zeros_like(push)
            # pushes.at: Jᵀp / dt over this period; else v + M⁻¹p after this step's update
            external = pushes.force(push) if pushes.active and pushes.through_physics else None
            q_next, v_next, reward, failed = env.transition(q, v, action, external=external)
            if state.contact_unconverged is not None and (missed := env.solver_misses()).any():
                missed = torch.from_numpy(missed[:n])
                state.contact_unconverged += per_member(missed, k_envs)
            diverged = env.divergence(v, action, q_next, v_next)
            if diverged is None:  # the usual step
                diverged = calm
            else:  # end the episode; its transition is not learnt from
                state.diverged += per_member(diverged.long(), k_envs)
                failed = failed | diverged
                reward = torch.where(diverged, nan, reward)
                q_next, v_next = env.reinit(q_next, v_next, diverged)
            q, v = q_next, v_next
            obs = env.observe(q, v)
            nxt.set("observation", obs)
            nxt.set("reward", reward)
            nxt.set("terminated", failed)
            if state.age is not None:  # the episode's time limit: truncated, not failed
                state.age += 1
                truncated = (state.age >= episode) & ~failed
                if k >= restart_until:  # starts.every_until: no more restarts
                    truncated = torch.zeros_like(truncated)
                state.age[failed | truncated] = 0
                nxt.set("truncated", truncated)
            if env.sensor_names:
                td.set("sensors", env.last_sensors)
            if lap:
                lap("physics")
            learner.update(td)
            if lap:
                lap("learner")

            value = td["state_value"]
            step_log.add(k, (td["observation"], action, value, td["td_error"], td["noise_std"],
                             *((env.last_sensors,) if env.sensor_names else ()),
                             *((push,) if pushes.active else ()), failed, diverged))  # fmt: skip
            if gram_every and gamma and k % gram_every == 0 and "td_direction" in td.keys():
                phi, psi = td["features"][::k_envs], td["td_direction"][::k_envs]  # robot 0's
                state.moments = state.moments or TDMoments.zeros(b, phi.shape[1])
                state.moments.add(phi, (phi - psi) / gamma)  # φ' from ψ = φ − γφ'
            if k >= window_start:
                state.value_sum += per_member(value, k_envs, "mean")
                if state.task_error_sum is not None:  # the state reached, before any re-init
                    state.task_error_sum += per_member(env.task_error(q, v), k_envs, "mean")
            if stats is not None and k % every == 0 and k // every < len(stats):
                stats[k // every] = row_quantiles(stat_signals(td), quantiles)
            if lap:
                lap("logging")
            if failed.numpy().any():  # numpy on views: a fraction of torch's per-op cost
                members = np.flatnonzero(failed.numpy()) // k_envs
                if k_envs == 1:  # each member once
                    failures[members] += 1
                else:  # a member's K robots may fail together
                    np.add.at(failures, members, 1)
                for i in members.tolist():
                    state.failure_steps[i].append(k)
                q, v = env.reinit(q, v, failed)
                obs = env.observe(q, v)
            if state.age is not None and truncated.any():  # a new episode from a start
                q, v = env.reinit(q, v, truncated)
                obs = env.observe(q, v)
            if lap:
                lap("physics")
            if monitor is not None and k % monitor.every == 0:
                monitor.record(k, td, state.failures, state.failure_steps, stats)
            if pushes.active and not pushes.through_physics:  # the next step starts from it
                v = pushes.apply(q, v, push)
                obs = env.observe(q, v)
            bar.update()
            if lap:
                lap("loop")
            if on_checkpoint and ckpt_every and (k + 1) % ckpt_every == 0 and k + 1 < steps:
                step_log.flush()  # the record's rows before k + 1, on disk before the checkpoint
                for record in records:
                    sync(record)
                state.step, state.q, state.v = k + 1, q, v
                state.wall_time += time.perf_counter() - t0
                on_checkpoint(checkpoint(cfg, env, learner, state))
                t0 = time.perf_counter()
    step_log.flush()
    for record in records:
        sync(record)
    bar.close()
    state.step, state.q, state.v = steps, q, v
    state.wall_time += time.perf_counter() - t0

"""pinrl's robots as Gymnasium envs: ``import framework.ecosystem.gym``, then ``gymnasium.make``.

Importing this module registers ``pinrl/<robot>-v0`` for every registered robot, in-tree and
third-party (entry points) alike::

    import gymnasium, framework.ecosystem.gym
    env = gymnasium.make("pinrl/pendulum-v0", effort_limit=3.0)      # one robot
    envs = gymnasium.make_vec("pinrl/leg_balance-v0", num_envs=64)   # one batched PinocchioEnv

- ``make`` kwargs are the robot's config fields (``pinrl-train --help-fields robot``), plus
  ``dt``, ``integrator``, ``substeps`` (as ``env.*``), ``starts`` (``starts.mode``: fixed,
  uniform or gaussian over the robot's start box) and ``max_episode_steps`` (default 1000).
- Observation: the robot's x (float64), an unbounded Box (:func:`observation_box`). Action:
  the actuator commands u [nu], a Box of ± the robot's effort limits; the env clips u to it,
  as in training.
- Reward: the robot's, at the state reached. ``terminated``: the robot's failure (or a
  diverged step: ``info["diverged"]``); ``truncated``: the time limit.
- Episodes start as pinrl's members do: the first after ``reset(seed=…)`` at the robot's
  initial state, the later ones at its re-initial state (``starts=fixed``, the paper's); with
  ``starts=uniform|gaussian`` each one draws from the start box, with the generator pinrl
  gives the member of that seed. ``reset(seed=s)`` is reproducible; the vector env's sub-env i
  takes seed s + i.
- The vector env is one :class:`~framework.env.PinocchioEnv` of ``num_envs`` robots (no Python
  loop per env, no subprocesses), with Gymnasium's ``AutoresetMode.NEXT_STEP``: the step after
  an episode ends resets that sub-env, ignores its action, and returns reward 0, not done.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from framework.config import EnvConfig
from framework.env import PinocchioEnv
from framework.errors import ConfigError
from framework.robot import ROBOTS
from framework.starts import START_MODES, StartConfig, StartDistribution
from framework.tasks import task_class

NAMESPACE = "pinrl"
EPISODE_STEPS = 1000
"""Default time limit in control steps (10 s at the default 0.01 s)."""
ENV_FIELDS = ("dt", "integrator", "substeps")


def env_id(robot: str) -> str:
    """The Gymnasium id of a robot: ``pinrl/<robot>-v0``."""
    return f"{NAMESPACE}/{robot}-v0"


def build(robot: str, num_envs: int, kwargs: dict[str, Any]) -> tuple[PinocchioEnv, str]:
    """The batched env of ``num_envs`` robots that ``make`` kwargs describe, and its start mode.

    Raises ConfigError naming the field for an unknown field or a bad value.
    """
    kwargs = dict(kwargs)
    starts = kwargs.pop("starts", "fixed")
    if starts not in START_MODES:
        raise ConfigError("starts", starts, ", ".join(START_MODES))
    env_cfg = EnvConfig(**{k: kwargs.pop(k) for k in ENV_FIELDS if k in kwargs})
    cls = ROBOTS.get(robot)
    fields = [f.name for f in dataclasses.fields(cls.config_class) if f.name != "name"]
    for key in kwargs:
        if key not in fields:
            allowed = ", ".join([*fields, *ENV_FIELDS, "starts", "max_episode_steps"])
            raise ConfigError(key, kwargs[key], f"a field of robot {robot!r}: {allowed}")
    try:
        cfg = OmegaConf.merge(OmegaConf.structured(cls.config_class), kwargs)
    except OmegaConfBaseException as exc:
        key = getattr(exc, "key", None) or next(iter(kwargs), "robot")
        raise ConfigError(str(key), kwargs.get(key), str(exc).splitlines()[0]) from None
    robot_cfg = OmegaConf.to_object(cfg)
    instance = task_class(cls, robot_cfg.task, robot)(robot_cfg)  # robot.task: its task's class
    start = StartDistribution(StartConfig(mode=starts), instance, list(range(num_envs)))
    env = PinocchioEnv(instance, num_envs, env_cfg.dt, env_cfg.integrator, env_cfg.substeps,
                       env_cfg.parallel_threshold, env_cfg.max_acceleration, start)  # fmt: skip
    return env, starts


def observation_box(obs_dim: int) -> spaces.Box:
    """x's Box: unbounded, as Gymnasium's MuJoCo envs. The model's position and velocity
    limits are where pinrl's leg robots fail, and the state that fails lies past them (a
    random first step of leg_swing reaches 10.6 rad/s against a 7 rad/s limit)."""
    return spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float64)


class Episodes:
    """Per sub-env episode starts: the first after a seeding at the initial state, later ones
    at the re-initial state (or drawn), through the env's :class:`StartDistribution`."""

    def __init__(self, env: PinocchioEnv, mode: str):
        self.env, self.mode = env, mode
        self.fresh = np.ones(env.batch_size[0], dtype=bool)

    def seed(self, seed: int | None) -> None:
        """Reseed sub-env i with seed + i (its own start generator); None keeps the streams."""
        n = self.env.batch_size[0]
        if seed is not None:
            self.env.starts.reseed([seed + i for i in range(n)])
            if self.env.commands is not None:
                self.env.commands.reseed([seed + i for i in range(n)])
            self.fresh[:] = True

    def start(self, mask: np.ndarray, q: torch.Tensor, v: torch.Tensor):
        """(q, v) with the sub-envs in ``mask`` at the start of a new episode."""
        starts, first = self.env.starts, torch.from_numpy(mask & self.fresh)
        if self.env.commands is not None:  # each new episode's own command
            self.env.commands.restart(mask)
        if starts.generators:  # drawn: initial() and reinit() draw alike
            q, v = starts.reinit(q, v, torch.from_numpy(mask))
        else:
            q, v = starts.reinit(q, v, torch.from_numpy(mask & ~self.fresh))
            q = torch.where(first[:, None], starts.q_init, q)
            v = torch.where(first[:, None], starts.v_init, v)
        self.fresh[mask] = False
        return q, v


def step_batch(env: PinocchioEnv, q, v, action: np.ndarray):
    """One control period of every sub-env: (q', v', reward, failed, diverged) as in training."""
    u = torch.as_tensor(np.asarray(action, dtype=np.float64)).reshape(-1, env.nu)
    q_next, v_next, reward, failed = env.transition(q, v, u)
    diverged = env.diverged(v, u, q_next, v_next)
    return q_next, v_next, reward, failed | diverged, diverged


class PinocchioGymEnv(gym.Env):
    """One pinrl robot as a ``gymnasium.Env`` (module doc); kwargs as ``gymnasium.make``'s."""

    metadata = {"render_modes": []}

    def __init__(self, robot: str = "pendulum", **kwargs):
        self.sim, mode = build(robot, 1, kwargs)
        self.episodes = Episodes(self.sim, mode)
        self.observation_space = observation_box(self.sim.obs_dim)
        self.action_space = spaces.Box(-self.sim.tau_max.numpy(), self.sim.tau_max.numpy(),
                                       dtype=np.float64)  # fmt: skip
        self._q, self._v = self.sim.q_init.clone(), self.sim.v_init.clone()

    def _obs(self) -> np.ndarray:
        return self.sim.observe(self._q, self._v)[0].numpy().copy()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode (module doc); ``seed`` restarts the start stream."""
        super().reset(seed=seed)
        self.episodes.seed(seed)
        self._q, self._v = self.episodes.start(np.ones(1, dtype=bool), self._q, self._v)
        return self._obs(), {}

    def step(self, action):
        """One control period: (x', reward, terminated, False, {"diverged": …})."""
        self._q, self._v, reward, done, diverged = step_batch(self.sim, self._q, self._v, action)
        info = {"diverged": bool(diverged[0])}
        return self._obs(), float(reward[0]), bool(done[0]), False, info


class PinocchioVectorEnv(VectorEnv):
    """``num_envs`` pinrl robots in one batched PinocchioEnv (module doc)."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, robot: str = "pendulum", num_envs: int = 1,
                 max_episode_steps: int = EPISODE_STEPS, **kwargs):  # fmt: skip
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ConfigError("num_envs", num_envs, "an integer ≥ 1")
        self.sim, mode = build(robot, num_envs, kwargs)
        self.num_envs, self.max_episode_steps = num_envs, int(max_episode_steps)
        self.episodes = Episodes(self.sim, mode)
        self.single_observation_space = observation_box(self.sim.obs_dim)
        high = self.sim.tau_max.numpy()
        self.single_action_space = spaces.Box(-high, high, dtype=np.float64)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._q, self._v = self.sim.q_init.clone(), self.sim.v_init.clone()
        self._steps = np.zeros(num_envs, dtype=np.int64)
        self._done = np.zeros(num_envs, dtype=bool)

    def _obs(self) -> np.ndarray:
        return self.sim.observe(self._q, self._v).numpy().copy()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode in every sub-env; sub-env i takes seed + i."""
        super().reset(seed=seed)
        self.episodes.seed(seed)
        every = np.ones(self.num_envs, dtype=bool)
        self._q, self._v = self.episodes.start(every, self._q, self._v)
        self._steps[:], self._done[:] = 0, False
        return self._obs(), {}

    def step(self, actions):
        """One period of every sub-env; those whose episode ended last step are reset instead."""
        q, v, reward, terminated, diverged = step_batch(self.sim, self._q, self._v, actions)
        reward, terminated = reward.numpy().copy(), terminated.numpy().copy()
        self._steps += 1
        truncated = self._steps >= self.max_episode_steps
        restart = self._done
        if restart.any():  # NEXT_STEP autoreset: these start afresh, their action unused
            keep = torch.from_numpy(~restart)[:, None]
            q, v = torch.where(keep, q, self._q), torch.where(keep, v, self._v)
            q, v = self.episodes.start(restart, q, v)
            self._steps[restart] = 0
            reward[restart], terminated[restart], truncated[restart] = 0.0, False, False
        self._q, self._v = q, v
        self._done = terminated | truncated
        info = {"diverged": diverged.numpy() & ~restart}
        return self._obs(), reward, terminated, truncated, info


def _with_ids(make, ident: str, **kwargs):
    try:
        return make(ident, **kwargs)
    except (gym.error.NameNotFound, gym.error.NamespaceNotFound) as exc:
        if not ident.startswith(f"{NAMESPACE}/"):
            raise
        raise type(exc)(f"{exc} pinrl ids: {', '.join(register_robots())}") from None


def make(ident: str, **kwargs) -> gym.Env:
    """``gymnasium.make``, whose error for an unknown pinrl id also lists the pinrl ids."""
    return _with_ids(gym.make, ident, **kwargs)


def make_vec(ident: str, num_envs: int = 1, **kwargs) -> VectorEnv:
    """``gymnasium.make_vec``, whose error for an unknown pinrl id also lists the pinrl ids."""
    return _with_ids(gym.make_vec, ident, num_envs=num_envs, **kwargs)


def register_robots() -> list[str]:
    """Register ``pinrl/<robot>-v0`` for every registered robot; returns the ids."""
    ids = []
    for name in ROBOTS.names():
        ident = env_id(name)
        if ident not in gym.registry:
            gym.register(
                ident,
                entry_point=PinocchioGymEnv,
                vector_entry_point=PinocchioVectorEnv,
                max_episode_steps=EPISODE_STEPS,
                kwargs={"robot": name},
            )
        ids.append(ident)
    return ids


IDS = register_robots()
"""The ids this import registered (``pinrl/<robot>-v0`` per robot)."""

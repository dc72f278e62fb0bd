"""Stable-Baselines3's ``VecEnv`` over one batched PinocchioEnv (``pip install 'pinrl[sb3]'``).

SB3 drives its n envs through its own ``VecEnv`` API, not Gymnasium's ``VectorEnv``; this
adapter gives it pinrl's batched env directly (one physics call per step for all n robots, no
Python loop per env, no subprocesses), built from the same ``make`` kwargs as
:mod:`framework.ecosystem.gym`'s envs, with SB3's semantics:

- actions are normalised, a ∈ [−1, 1]^nu, u = a·u_max (SB3's advice for Box actions), or
  u = clip(u₀ + a·r) around a given ``action_offset`` u₀ over ``action_range`` r (e.g. the
  holding torques, as pinrl's ``learner.action_offset=equilibrium`` with its ``u_max``);
- an env whose episode ends (the robot's failure, or the time limit) is reset in the same step:
  its ``obs`` is the new start, ``infos[i]["terminal_observation"]`` the state reached, and
  ``infos[i]["TimeLimit.truncated"]`` tells a time limit from a failure; the time limit is
  ``max_episode_steps``, by default the task's own (a swing-up's ``episode_seconds``, as in
  ``pinrl-train``), else none;
- episodes start as :mod:`framework.ecosystem.gym`'s do (the first at the initial state, then the
  re-initial one, or drawn from the start box); env i of ``seed(s)`` takes seed s + i.

:attr:`PinocchioVecEnv.failure_steps` keeps, per env, the global steps at which it failed,
from which the baseline's summary counts failures and success as ``pinrl-train`` does.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from framework.ecosystem.gym import Episodes, build, observation_box, step_batch


class PinocchioVecEnv(VecEnv):
    """``num_envs`` robots of ``robot`` as one SB3 VecEnv (module doc)."""

    def __init__(self, robot: str, num_envs: int = 1, max_episode_steps: int | None = None,
                 action_offset: np.ndarray | None = None, action_range: np.ndarray | None = None,
                 **kwargs):  # fmt: skip
        self.sim, mode = build(robot, num_envs, kwargs)
        self.episodes = Episodes(self.sim, mode)
        self.u_max = self.sim.tau_max.numpy()
        self.u_offset = np.zeros_like(self.u_max) if action_offset is None else action_offset
        self.u_range = self.u_max if action_range is None else np.asarray(action_range, float)
        nu = self.sim.nu
        self.render_mode = None  # SB3 asks every env for it
        super().__init__(num_envs, observation_box(self.sim.obs_dim),
                         spaces.Box(-1.0, 1.0, shape=(nu,), dtype=np.float32))  # fmt: skip
        episode = self.sim.robot.episode_seconds  # the task's time limit (a swing-up's)
        if max_episode_steps is None and episode is not None:
            max_episode_steps = max(1, round(episode / self.sim.dt))
        self.max_episode_steps = max_episode_steps
        self._q, self._v = self.sim.q_init.clone(), self.sim.v_init.clone()
        self._steps = np.zeros(num_envs, dtype=np.int64)
        self._actions = np.zeros((num_envs, nu))
        self.step_count = 0
        """Control steps taken by every env since construction."""
        self.failure_steps: list[list[int]] = [[] for _ in range(num_envs)]
        self._seed: int | None = None

    def _obs(self) -> np.ndarray:
        return self.sim.observe(self._q, self._v).numpy().copy()

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seed the next reset: env i takes seed + i."""
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def reset(self) -> np.ndarray:
        """Start an episode in every env."""
        self.episodes.seed(self._seed)
        self._seed = None
        every = np.ones(self.num_envs, dtype=bool)
        self._q, self._v = self.episodes.start(every, self._q, self._v)
        self._steps[:] = 0
        return self._obs()

    def step_async(self, actions: np.ndarray) -> None:
        """Hold the normalised actions [n, nu] for :meth:`step_wait`."""
        self._actions = self.policy_torque(actions).numpy()

    def step_wait(self):
        """One period of every env; the ended ones restart in the same call (module doc)."""
        q, v, reward, terminated, _ = step_batch(self.sim, self._q, self._v, self._actions)
        reward, terminated = reward.numpy().astype(np.float32), terminated.numpy()
        self._steps += 1
        truncated = np.zeros_like(terminated)
        if self.max_episode_steps is not None:
            truncated = (self._steps >= self.max_episode_steps) & ~terminated
        done = terminated | truncated
        final = self.sim.observe(q, v).numpy()
        for i in terminated.nonzero()[0].tolist():
            self.failure_steps[i].append(self.step_count)
        self.step_count += 1
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done.any():
            q, v = self.episodes.start(done, q, v)
            self._steps[done] = 0
            for i in done.nonzero()[0].tolist():
                infos[i] = {"terminal_observation": final[i],
                            "TimeLimit.truncated": bool(truncated[i])}  # fmt: skip
        self._q, self._v = q, v
        return self._obs(), reward, done, infos

    def policy_torque(self, actions: np.ndarray) -> torch.Tensor:
        """u = clip(u₀ + a·r) [n, nu] of normalised actions a (module doc)."""
        a = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
        return torch.from_numpy(np.clip(self.u_offset + a * self.u_range, -self.u_max, self.u_max))

    def close(self) -> None:
        """Nothing to release: the robots live in this process."""

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """The adapter's attribute, once per env."""
        return [getattr(self, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        """Set an attribute of the adapter (all envs share it)."""
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        """Call a method of the adapter, once per env."""
        return [getattr(self, method_name)(*args, **kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        """No env is wrapped (there are no per-env objects)."""
        return [False] * len(self._indices(indices))

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)

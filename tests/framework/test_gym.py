"""Gymnasium envs of every robot: the checker, bit-for-bit agreement with PinocchioEnv,
NEXT_STEP autoreset, reproducible seeding, and one-line errors."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import framework.ecosystem.gym as pg
from framework.env import PinocchioEnv
from framework.errors import ConfigError
from framework.robot import ROBOTS, make_robot
from framework.starts import StartConfig, StartDistribution


def test_every_registered_robot_has_an_id_including_the_plugins():
    assert set(pg.IDS) == {f"pinrl/{name}-v0" for name in ROBOTS.names()}
    assert "pinrl/double_pendulum-v0" in pg.IDS  # the third-party plugin of tests/plugins


@pytest.mark.parametrize("ident", sorted(pg.register_robots()))
def test_gymnasiums_env_checker_passes(ident):
    env = gym.make(ident)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # advice only: normalise the Box, bound the obs
        check_env(env.unwrapped)
    assert env.action_space.shape == (env.unwrapped.sim.nu,)
    np.testing.assert_array_equal(env.action_space.high, env.unwrapped.sim.tau_max.numpy())
    assert env.spec.max_episode_steps == pg.EPISODE_STEPS


def torchrl_rollout(env: PinocchioEnv, actions: np.ndarray):
    """States, rewards and dones of PinocchioEnv's own (TorchRL) step and partial reset."""
    td = env.reset()
    obs, rewards, dones = [td["observation"].clone()], [], []
    for a in actions:
        td.set("action", torch.from_numpy(a))
        out, td = env.step_and_maybe_reset(td)
        rewards.append(out["next", "reward"][:, 0].clone())
        dones.append(out["next", "done"][:, 0].clone())
        obs.append(out["next", "observation"].clone())
    return torch.stack(obs).numpy(), torch.stack(rewards).numpy(), torch.stack(dones).numpy()


def bang(steps: int, n: int, nu: int, size: float, seed: int = 0) -> np.ndarray:
    """Random ±size commands [steps, n, nu]: the pendulum falls now and then."""
    rng = np.random.default_rng(seed)
    return size * np.sign(rng.standard_normal((steps, n, nu)))


def test_the_single_env_is_pinocchio_env_bit_for_bit_across_failures():
    gym_env = gym.make("pinrl/pendulum-v0").unwrapped
    sim = PinocchioEnv(make_robot(ROBOTS.get("pendulum").config_class()), 1)
    actions = bang(400, 1, 1, 2.0)
    ref_obs, ref_r, ref_done = torchrl_rollout(sim, actions)
    assert ref_done.sum() >= 2  # the comparison crosses failures and re-initialisations
    obs, _ = gym_env.reset(seed=0)
    np.testing.assert_array_equal(obs, ref_obs[0, 0])
    for k, a in enumerate(actions):
        obs, r, terminated, truncated, _ = gym_env.step(a[0])
        assert r == ref_r[k, 0] and terminated == ref_done[k, 0] and not truncated
        np.testing.assert_array_equal(obs, ref_obs[k + 1, 0])  # the state reached
        if terminated:  # PinocchioEnv re-initialises in the same call; Gymnasium: reset()
            gym_env.reset()


def test_the_vector_env_is_one_batched_env_with_next_step_autoreset():
    n, steps = 4, 400
    envs = gym.make_vec("pinrl/pendulum-v0", num_envs=n, max_episode_steps=150)
    assert isinstance(envs, pg.PinocchioVectorEnv) and envs.sim.batch_size[0] == n
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    singles = [gym.make("pinrl/pendulum-v0", max_episode_steps=150) for _ in range(n)]
    actions = bang(steps, n, 1, 2.0, seed=3)
    obs, _ = envs.reset(seed=5)
    single_obs = [e.reset(seed=5 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.stack(single_obs))
    ended = np.zeros(n, dtype=bool)
    saw = {"terminated": 0, "truncated": 0, "autoreset": 0}
    for k in range(steps):
        obs, r, term, trunc, _ = envs.step(actions[k])
        for i, e in enumerate(singles):
            if ended[i]:  # the step after an episode's end: reset, action ignored, reward 0
                first, _ = e.reset()
                np.testing.assert_array_equal(obs[i], first)
                assert r[i] == 0 and not term[i] and not trunc[i]
                saw["autoreset"] += 1
                continue
            o, ri, ti, tri, _ = e.step(actions[k, i])
            np.testing.assert_array_equal(obs[i], o)
            assert (r[i], term[i], trunc[i]) == (ri, ti, tri)
        ended = term | trunc
        saw["terminated"] += int(term.sum())
        saw["truncated"] += int(trunc.sum())
    assert min(saw.values()) >= 1, saw  # all three cases were exercised


def test_reset_seed_is_reproducible_and_draws_the_members_starts():
    a = gym.make("pinrl/cartpole-v0", starts="uniform").unwrapped
    b = gym.make("pinrl/cartpole-v0", starts="uniform").unwrapped
    first = [a.reset(seed=7)[0], a.reset()[0], a.reset()[0]]
    second = [b.reset(seed=7)[0], b.reset()[0], b.reset()[0]]
    np.testing.assert_array_equal(np.stack(first), np.stack(second))
    assert not np.array_equal(first[0], first[1])  # every episode draws its own start
    assert not np.array_equal(a.reset(seed=8)[0], first[0])
    robot = make_robot(ROBOTS.get("cartpole").config_class())
    member = StartDistribution(StartConfig(mode="uniform"), robot, [7]).draw(0)
    np.testing.assert_array_equal(first[0], member.numpy())  # pinrl's member of seed 7
    fixed = gym.make("pinrl/pendulum-v0").unwrapped
    starts = fixed.sim.starts
    np.testing.assert_array_equal(fixed.reset(seed=1)[0], np.r_[starts.q_init[0], starts.v_init[0]])
    np.testing.assert_array_equal(fixed.reset()[0], np.r_[starts.q_reinit[0], starts.v_reinit[0]])


def test_make_kwargs_are_the_robots_fields():
    env = gym.make("pinrl/pendulum-v0", effort_limit=3.0, dt=0.02, integrator="euler").unwrapped
    assert env.action_space.high.tolist() == [3.0] and env.sim.dt == 0.02
    assert env.sim.integrator == "euler"


def test_the_task_kwarg_builds_the_swingup_with_its_wrapped_observation():
    env = gym.make("pinrl/pendulum-v0", task="swingup", dt=0.05, starts="uniform").unwrapped
    obs, _ = env.reset(seed=3)
    assert obs.shape == (3,) and abs(obs[0] ** 2 + obs[1] ** 2 - 1) < 1e-12  # (cos, sin, θ̇)
    with pytest.raises(ConfigError, match="robot.task='run' is invalid; allowed: .*swingup"):
        gym.make("pinrl/pendulum-v0", task="run")


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"masss": 2}, "masss=2 is invalid; allowed: a field of robot 'pendulum': effort_limit"),
        ({"effort_limit": "abc"}, "effort_limit='abc' is invalid"),
        ({"starts": "random"}, "starts='random' is invalid; allowed: fixed, uniform, gaussian"),
    ],
)
def test_a_bad_kwarg_is_one_line_naming_the_field(kwargs, message, reliability):
    with pytest.raises(ConfigError) as err:
        gym.make("pinrl/pendulum-v0", **kwargs)
    reliability(f"gymnasium.make('pinrl/pendulum-v0', {kwargs})", "ConfigError, one line naming "
                "the field", str(err.value))  # fmt: skip
    assert message in str(err.value) and "\n" not in str(err.value)


def test_an_unknown_id_is_gymnasiums_error_naming_it_and_the_pinrl_ids(reliability):
    with pytest.raises(gym.error.NameNotFound, match="`nosuch` doesn't exist in namespace pinrl"):
        gym.make("pinrl/nosuch-v0")
    with pytest.raises(gym.error.NameNotFound) as err:
        pg.make("pinrl/nosuch-v0")
    reliability("framework.ecosystem.gym.make('pinrl/nosuch-v0')",
                "Gymnasium's NameNotFound naming the "
                "id, with the pinrl ids", str(err.value))  # fmt: skip
    assert "pinrl ids: pinrl/acrobot-v0, " in str(err.value)
    assert all(ident in str(err.value) for ident in pg.IDS)
    with pytest.raises(gym.error.NameNotFound, match="pinrl ids: "):
        pg.make_vec("pinrl/nosuch-v0", num_envs=2)


def test_a_vector_of_contact_robots_steps_in_one_call():
    envs = gym.make_vec("pinrl/leg_stand-v0", num_envs=3)
    obs, _ = envs.reset(seed=0)
    u = np.tile(envs.sim.robot.equilibrium()[2], (3, 1))  # u_eq [nu]: hold the posture
    for _ in range(5):
        obs, r, term, trunc, _ = envs.step(u)
    assert obs.shape == (3, 12) and not term.any() and np.isfinite(obs).all()

"""pinrl-baseline sb3: SB3's PPO on the pendulum through the batched VecEnv, scored by pinrl."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import DummyVecEnv

import framework.ecosystem.gym  # noqa: F401  (registers the Gymnasium ids)
from framework.ecosystem.sb3 import PinocchioVecEnv
from framework.tools import baseline


def test_the_vec_env_is_sb3s_dummy_vec_env_of_the_gymnasium_env_bit_for_bit():
    """Same actions: the batched adapter and SB3's own DummyVecEnv over the Gymnasium env
    (time limit off, normalised actions) agree on obs, rewards, dones and terminal states."""
    import gymnasium as gym
    from gymnasium.wrappers import RescaleAction

    n = 3
    ours = PinocchioVecEnv("pendulum", n)
    ours.seed(11)

    def make():
        return RescaleAction(gym.make("pinrl/pendulum-v0", max_episode_steps=10**9), -1.0, 1.0)

    theirs = DummyVecEnv([make] * n)
    theirs.seed(11)  # env i: seed 11 + i at the next reset
    np.testing.assert_array_equal(ours.reset(), theirs.reset())
    rng = np.random.default_rng(0)
    dones = 0
    for _ in range(300):
        a = (np.sign(rng.standard_normal((n, 1))) * 0.5).astype(np.float32)  # u = ±2.5 exactly
        o1, r1, d1, i1 = ours.step(a)
        o2, r2, d2, i2 = theirs.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(d1, d2)
        np.testing.assert_allclose(r1, r2, rtol=1e-6)
        for a_info, b_info in zip(i1, i2):
            if "terminal_observation" in a_info:
                np.testing.assert_array_equal(a_info["terminal_observation"],
                                              b_info["terminal_observation"])  # fmt: skip
        dones += int(d1.sum())
    assert dones >= 2
    assert sum(len(s) for s in ours.failure_steps) == dones


def test_a_short_sb3_ppo_run_writes_pinrl_s_summary_fields(tmp_path):
    out = tmp_path / "sb3"
    args = ["sb3", "--seeds", "2", "--seed", "5", "--out", str(out), "--sb3", "n_steps=256",
            "experiment=pendulum_ppo", "sim_time=2", "num_envs=4",
            "eval.grid_points=5"]  # fmt: skip
    assert baseline.main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["learner"] == "sb3_ppo" and summary["robot"] == "pendulum"
    assert summary["seeds"] == [5, 6] and summary["num_envs"] == 4
    assert summary["steps"] == 256  # one rollout of 256 steps per env covers the 200 asked
    assert summary["sb3_hyperparameters"]["n_steps"] == 256
    assert len(summary["failures"]) == 2 and len(summary["basin"]) == 2
    assert summary["eval_starts"] == 25 and summary["basin_lqr"] > 0.5
    assert all(0 <= b <= 1 for b in summary["basin"] + summary["basin_vs_lqr"])
    for key in ("success", "success_rate", "last_failure_time", "wall_time", "success_rule"):
        assert key in summary
    assert sorted(p.name for p in (out / "models").iterdir()) == ["seed_5.zip", "seed_6.zip"]
    assert "| pendulum | pendulum_ppo | sb3_ppo | 4 |" in (out / "baseline.md").read_text()
    from stable_baselines3 import PPO

    model = PPO.load(out / "models" / "seed_5.zip", device="cpu")
    action, _ = model.predict(np.zeros((1, 2)), deterministic=True)
    assert action.shape == (1, 1) and torch.isfinite(torch.as_tensor(action)).all()


@pytest.mark.parametrize(
    "args,message",
    [
        (["sb3", "--algo", "dqn"], "argument --algo: invalid choice: 'dqn'"),
        (["sb3", "pushes.rate=1"], "pushes.rate > 0 is not in the Gymnasium env"),
        (["sb3", "--sb3", "=3", "sim_time=1"], "--sb3='=3' is invalid; allowed: KEY=VALUE"),
        (["sb3", "--sb3", "n_stepz=3", "sim_time=1"], "--sb3: "),
        (["sb3", "robot.effort_limit=x"], "robot.effort_limit"),
    ],
)
def test_bad_input_is_one_line_and_writes_no_summary(args, message, tmp_path, capsys,
                                                     reliability):  # fmt: skip
    out = tmp_path / "out"
    assert baseline.main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    reliability(f"pinrl-baseline {' '.join(args)}", "exit 2, one line naming it, nothing written",
                err.strip())  # fmt: skip
    assert err.startswith("pinrl-baseline: error: ") and err.count("\n") == 1, err
    assert message in err, err
    assert not out.exists()  # nothing written


def test_sac_runs_through_the_same_path(tmp_path):
    out = tmp_path / "sac"
    args = ["sb3", "--algo", "sac", "--seeds", "1", "--out", str(out), "--sb3",
            "learning_starts=50", "experiment=pendulum_ppo", "sim_time=1", "num_envs=2",
            "eval.grid_points=3"]  # fmt: skip
    assert baseline.main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["learner"] == "sb3_sac" and summary["steps"] == 100  # SAC: exactly the budget
    assert summary["sb3_hyperparameters"]["ent_coef"] == "auto" and len(summary["basin"]) == 1


def test_the_vec_env_keeps_the_swingups_time_limit():
    from framework.ecosystem.sb3 import PinocchioVecEnv

    vec = PinocchioVecEnv("pendulum", 2, task="swingup", dt=0.05, starts="uniform")
    assert vec.max_episode_steps == 200  # episode_seconds 10 s, as pinrl-train's
    assert PinocchioVecEnv("pendulum", 1).max_episode_steps is None  # balance: until it fails


def test_an_action_offset_centres_the_actions_on_the_holding_torques():
    """leg_balance from upright: a = 0 with u = a·u_max lets the leg fall within a few steps;
    with the offset u = u_eq + a·r it holds (the parametrisation of pinrl's leg presets)."""
    from framework.control.linearize import equilibrium

    bare = PinocchioVecEnv("leg_balance", 2)
    u_eq = np.asarray(equilibrium(bare.sim.robot).tau, dtype=np.float64)
    held = PinocchioVecEnv("leg_balance", 2, action_offset=u_eq, action_range=[50.0, 100, 50])
    for env in (bare, held):
        env.seed(0)
        env.reset()
    zero = np.zeros((2, 3))
    for _ in range(50):
        bare.step(zero), held.step(zero)
    assert sum(map(len, bare.failure_steps)) >= 2 and sum(map(len, held.failure_steps)) == 0
    np.testing.assert_array_equal(held.policy_torque(np.ones((1, 3)))[0], u_eq + [50, 100, 50])


def test_pinrl_train_and_the_baseline_judge_success_by_one_rule():
    # item 10 of issue 29: RunResult.success compared times (t < sim_time/2), the baseline step
    # counts; with sim_time/dt not whole they disagreed
    import dataclasses

    from framework.run_result import succeeded
    from framework.trainer import train
    from tests.conftest import train_config

    r = train(train_config("sim_time=1.005", "num_seeds=2"))
    assert r.cfg.steps == 100  # round(100.5)
    # a failure at step 49 is of x_50, at t = 0.5 s < 1.005/2 but not in the first 50 steps
    judged = dataclasses.replace(r, failure_steps=[[49], [3, 48]])  # one list per member
    assert judged.success() == [False, True] == [succeeded(49, 100), succeeded(48, 100)]
    sb3 = [baseline.outcome([steps], 100, 0.01) for steps in judged.failure_steps]
    assert [o["success"] for o in sb3] == [False, True]
    assert [o["last_failure_time"] for o in sb3] == judged.last_failure_time() == [0.5, 0.49]

"""The LQR baseline: Riccati solutions by hand, the Learner API, and balancing on Pinocchio."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict

import framework.trainer as trainer
from framework.control.linearize import Linearization, linearize
from framework.env import PinocchioEnv
from framework.errors import ConfigError
from framework.learner import EnvInfo
from framework.robot import ROBOTS, make_robot
from learners.lqr import LQR, LQRConfig, lqr_gain, solve_care, solve_dare
from tests.conftest import train_config

G = 9.81


def make_env(name="pendulum", batch_size=1, **kw):
    return PinocchioEnv(make_robot(ROBOTS.get(name).config_class()), batch_size, **kw)


def make_lqr(env: PinocchioEnv, **cfg) -> LQR:
    """What framework.trainer.build gives, plus the bind it does not do (yet)."""
    robot = env.robot
    info = EnvInfo(
        batch_size=env.batch_size[0],
        obs_dim=env.obs_dim,
        action_dim=env.nu,
        action_max=env.tau_max,
        reinit_observation=robot.observation(env.q_reinit, env.v_reinit),
        dt=env.dt,
        seeds=list(range(env.batch_size[0])),
    )
    return LQR(LQRConfig(**cfg), info).bind(env)


def test_scalar_dare_by_hand():
    """x' = 2x + u, Q = R = 1: P = 1 + 4P − 4P²/(1 + P) ⇔ P² − 4P − 1 = 0, P = 2 + √5."""
    p = solve_dare(np.array([[2.0]]), np.array([[1.0]]), np.eye(1), np.eye(1))
    assert p.item() == pytest.approx(2 + math.sqrt(5), rel=1e-13)
    lin = Linearization(np.zeros(1), np.zeros(0), np.zeros(1), np.zeros((1, 1)), np.zeros((1, 1)))
    lin.Ad, lin.Bd = np.array([[2.0]]), np.array([[1.0]])
    k, _ = lqr_gain(lin, np.eye(1), np.eye(1), discrete=True)
    assert k.item() == pytest.approx(2 * p.item() / (1 + p.item()), rel=1e-13)


def test_pendulum_care_by_hand():
    """A = [[0, 1], [a, 0]], B = [0, 1]ᵀ, Q = I, R = 1: p12 = a + √(a² + 1), p22 = √(2 p12 + 1),
    p11 = p22 (p12 − a); K = [p12, p22]."""
    lin = linearize(make_env().robot)
    p12 = G + math.sqrt(G**2 + 1)
    p22 = math.sqrt(2 * p12 + 1)
    k, p = lqr_gain(lin, np.eye(2), np.eye(1), discrete=False)
    np.testing.assert_allclose(p, [[p22 * (p12 - G), p12], [p12, p22]], rtol=1e-10)
    np.testing.assert_allclose(k, [[p12, p22]], rtol=1e-10)
    assert p12 == pytest.approx(19.6708, abs=1e-4)


def test_discrete_gain_tends_to_the_continuous_one_as_dt_shrinks():
    """Σ_k (δxᵀQδx + δuᵀRδu) ≈ (1/dt) ∫ …: same minimiser, so K_d → K_c, dt·P_d → P_c."""
    robot = make_env().robot
    k_c, p_c = lqr_gain(linearize(robot), np.eye(2), np.eye(1), discrete=False)
    k_d, p_d = lqr_gain(linearize(robot, dt=1e-4), np.eye(2), np.eye(1), discrete=True)
    np.testing.assert_allclose(k_d, k_c, rtol=1e-3)
    np.testing.assert_allclose(1e-4 * p_d, p_c, rtol=1e-3)


def test_riccati_without_a_stabilising_solution_is_refused():
    """ẋ = x with no input: nothing stabilises it."""
    with pytest.raises(ValueError, match="no stabilising solution"):
        solve_care(np.eye(1), np.zeros((1, 1)), np.eye(1), np.eye(1))
    with pytest.raises(ValueError, match="no stabilising solution"):
        solve_dare(2 * np.eye(1), np.zeros((1, 1)), np.eye(1), np.eye(1))


def test_act_and_update_follow_the_learner_api():
    env = make_env(batch_size=3)
    lqr = make_lqr(env)
    k, p = lqr.gain, lqr.cost_to_go
    obs = torch.tensor([[0.1, -0.2], [0.0, 0.0], [2.0, 0.0]], dtype=torch.float64)
    td = lqr.act(TensorDict({"observation": obs}, batch_size=[3]))
    expected = (-obs @ k.T).clamp(-5.0, 5.0)  # u_eq = 0, x_eq = 0 upright
    torch.testing.assert_close(td["action"], expected)
    assert td["action"][2].item() == -5.0  # clipped to the effort limit
    torch.testing.assert_close(td["state_value"], -torch.einsum("bi,ij,bj->b", obs, p, obs))
    assert td["state_value"][1].item() == 0.0 and (td["state_value"] <= 0).all()
    assert torch.equal(td["noise"], torch.zeros(3, 1, dtype=torch.float64))
    assert torch.equal(td["noise_std"], torch.zeros(3, dtype=torch.float64))
    lqr.update(td)
    assert torch.equal(td["td_error"], torch.zeros(3, dtype=torch.float64))
    assert lqr.state_dict() == {}  # the gain is derived, not learned


def test_act_before_bind_is_an_error():
    env = make_env()
    info = EnvInfo(1, 2, 1, env.tau_max, torch.zeros(1, 2, dtype=torch.float64), 0.01, [0])
    with pytest.raises(RuntimeError, match="bind"):
        LQR(LQRConfig(), info).act(TensorDict({"observation": torch.zeros(1, 2)}, [1]))


def test_bad_weights_are_refused():
    env = make_env()
    with pytest.raises(ConfigError, match=r"learner\.q_weights=\[1\.0\] is invalid"):
        make_lqr(env, q_weights=[1.0])
    with pytest.raises(ConfigError, match=r"learner\.q_weights"):
        make_lqr(env, q_weights=[1.0, -1.0])
    with pytest.raises(ConfigError, match=r"learner\.q_weights=\[0\.0, 0\.0\] .* detectable"):
        make_lqr(env, q_weights=[0.0, 0.0])  # Q = 0: "do nothing" is optimal, and unstable
    with pytest.raises(ConfigError, match=r"learner\.r_weight=0\.0 is invalid"):
        make_lqr(env, r_weight=0.0)


def test_heavier_angle_weight_gives_a_stiffer_gain():
    env = make_env()
    assert make_lqr(env, q_weights=[100.0, 1.0]).gain[0, 0] > make_lqr(env).gain[0, 0]


def test_every_robot_gets_a_stabilising_gain(robot_name):
    env = make_env(robot_name)
    if not env.robot.linearizable and env.robot.linear_surrogate() is None:
        with pytest.raises(ConfigError, match="learner='lqr' is invalid; allowed: a robot it can"):
            make_lqr(env)  # contacts and no surrogate: refused in one line
        return
    lqr = make_lqr(env)  # a contact robot with a surrogate: the surrogate's loop
    assert np.abs(lqr.closed_loop_eigenvalues()).max() < 1.0


INITIAL = [(0.011, 0.001), (0.1, 0.0), (0.2, 0.0), (-0.2, 0.0), (0.15, -0.5), (0.25, 0.0)]


@pytest.mark.parametrize("discrete", [True, False])
def test_pendulum_balances_20_s_on_the_pinocchio_dynamics(discrete):
    """From the paper's re-init state and larger angles up to 0.25 rad (failure at 0.3)."""
    env = make_env(batch_size=len(INITIAL))
    lqr = make_lqr(env, discrete=discrete)
    x0 = torch.tensor(INITIAL, dtype=torch.float64)
    q, v = x0[:, :1].clone(), x0[:, 1:].clone()
    td = TensorDict({}, batch_size=[len(INITIAL)])
    peak = torch.zeros(len(INITIAL), dtype=torch.float64)
    for _ in range(round(20.0 / env.dt)):
        td.set("observation", env.robot.observation(q, v))
        lqr.act(td)
        q, v, _, failed = env.transition(q, v, td["action"])
        assert not failed.any()
        peak = torch.maximum(peak, q[:, 0].abs())
    assert peak.max() < 0.3
    assert q.abs().max() < 1e-8 and v.abs().max() < 1e-8  # at rest upright


def test_trainer_runs_lqr_without_failure(monkeypatch):
    """pinrl-train's loop with experiment=lqr_pendulum (20 s), the bind patched into build."""
    build = trainer.build

    def build_and_bind(cfg):
        env, learner = build(cfg)
        learner.bind(env)
        return env, learner

    monkeypatch.setattr(trainer, "build", build_and_bind)
    cfg = train_config("experiment=lqr_pendulum", "log.figures=false")
    assert cfg.learner.name == "lqr" and cfg.sim_time == 20.0
    result = trainer.train(dataclasses.replace(cfg, num_seeds=2))
    assert result.failures.tolist() == [0, 0]
    assert abs(result.q).max() < 1e-6


def test_lqr_balances_the_leg_balance_chain_on_its_foot():
    """The humanoid counterpart: ankle, knee and hip offsets, the ZMP kept on the foot, 20 s."""
    from tests.conftest import train_config

    env, lqr = trainer.build(train_config("robot=leg_balance", "learner=lqr", "~experiment",
                                          "num_seeds=4"))  # fmt: skip
    q_eq = torch.as_tensor(lqr.x_eq[:3], dtype=torch.float64)
    offsets = torch.tensor([[0.011, 0, 0], [0.03, 0, 0], [-0.03, 0.05, 0], [0, 0.1, -0.1]],
                           dtype=torch.float64)  # fmt: skip
    q, v = q_eq + offsets, torch.zeros(4, 3, dtype=torch.float64)
    td = TensorDict({}, batch_size=[4])
    zmp = torch.zeros(4, dtype=torch.float64)
    for _ in range(round(20.0 / env.dt)):
        td.set("observation", env.robot.observation(q, v))
        lqr.act(td)
        q, v, _, failed = env.transition(q, v, td["action"])
        assert not failed.any()
        zmp = torch.maximum(zmp, env.last_sensors[:, 2].abs())
    assert zmp.max() < 0.1  # inside the foot's [-0.1, 0.1] m all along
    assert (q - q_eq).abs().max() < 1e-6 and v.abs().max() < 1e-6  # back at rest upright

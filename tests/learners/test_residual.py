"""Residual learning on the LQR: a zero learned part is the LQR; robots without one are refused."""

from __future__ import annotations

import pytest
import torch

from framework.control.lqr import lqr_controller
from framework.errors import ConfigError
from framework.trainer import build, train
from tests.conftest import train_config


@pytest.mark.parametrize(
    "learner",
    [("experiment=pendulum_robust",), ("experiment=pendulum_mlp",)],
    ids=["rbf", "mlp"],
)
def test_a_residual_learner_with_zero_learned_part_is_the_lqr(learner):
    env, res = build(train_config(*learner, "learner.action_offset=lqr"))
    lqr = lqr_controller(env.robot, env.dt)
    g = torch.Generator().manual_seed(0)
    obs = (torch.rand(50, 2, generator=g, dtype=torch.float64) - 0.5) * torch.tensor([0.5, 2.0])
    # every learner starts with a zero actor output (the paper's zero weights)
    assert torch.allclose(res.policy(obs[None])[0], obs @ -torch.from_numpy(lqr.gain).T)
    assert torch.allclose(lqr(obs), res.policy(obs[None])[0].clamp(-5, 5))


def test_a_residual_learner_starts_as_good_as_the_lqr():
    r = train(train_config("experiment=pendulum_robust", "learner.action_offset=lqr",
                           "sim_time=5", "learner.sigma0=0.1"))  # fmt: skip
    assert r.failures[0] == 0  # the LQR prior holds the re-initial state from the first step


def test_residual_on_a_robot_without_an_lqr_is_refused():
    from framework.robot import make_robot
    from learners.residual import LQROffset
    from robots.pendulum import Pendulum

    class AngleObserved(Pendulum):
        """The pendulum observed as (cos x, sin x, ẋ): no gain on x = (q, v) applies."""

        def observation(self, q, v):
            return torch.cat((torch.cos(q), torch.sin(q), v), dim=-1)

    robot = AngleObserved(make_robot(train_config().robot).cfg)
    with pytest.raises(ConfigError) as exc:
        LQROffset(robot, 0.01)
    assert exc.value.field == "learner.action_offset"
    assert "has no LQR prior: its observation is not x = (q, v)" in str(exc.value)


SOFT = ("learner.prior_gain_scale=[0.5,1.0,2.0]", "learner.prior_clip=[1.0,50.0,1000.0]")


@pytest.mark.parametrize("learner", ["sac", "ppo"])
def test_a_softened_prior_is_the_lqr_correction_scaled_then_clipped(learner):
    """u = u_eq + clip(−diag(g) K δx, ±c), per actuator, on leg_balance's three joints; and
    null g and c leave the LQR law bit for bit."""
    cfg = ("robot=leg_balance", f"learner={learner}", "learner.action_offset=lqr", "num_seeds=1")
    env, plain = build(train_config(*cfg))
    _, soft = build(train_config(*cfg, *SOFT))
    lqr = lqr_controller(env.robot, env.dt)
    k = torch.from_numpy(lqr.gain)
    x_eq = torch.cat((plain.prior.x_eq[:3], torch.zeros(3, dtype=torch.float64)))
    g = torch.Generator().manual_seed(3)
    obs = x_eq + (torch.rand(64, 6, generator=g, dtype=torch.float64) - 0.5) * 0.4
    correction = -(obs - x_eq) @ k.T
    assert torch.equal(plain.prior(obs), plain.prior.u_eq + correction)
    scaled = correction * torch.tensor([0.5, 1.0, 2.0], dtype=torch.float64)
    bound = torch.tensor([1.0, 50.0, 1000.0], dtype=torch.float64)
    expected = soft.prior.u_eq + torch.maximum(torch.minimum(scaled, bound), -bound)
    assert torch.allclose(soft.prior(obs), expected, rtol=0, atol=1e-12)
    assert (scaled[:, 0].abs() > 1.0).any()  # the clip acts on the ankle at these states


def test_the_softened_lqr_learner_holds_ankle_leans_the_lqr_tips_the_foot_on():
    """Hand-built starts on the foot that can tip (leg_stand): ankle leans of −0.08 and +0.1
    rad at rest. The LQR of the welded leg unloads the foot within 0.3 s; the softened law
    of the leg_stand_residual preset (its g and c) holds both for 5 s."""
    from framework.control.closed_loops import evaluation_env
    from framework.control.rollout import closed_loop
    from framework.starts import equilibrium_state

    preset = train_config("experiment=leg_stand_residual").learner
    soft = (f"learner.gain_scale={list(preset.prior_gain_scale)}",
            f"learner.correction_clip={list(preset.prior_clip)}")  # fmt: skip
    first = {}
    for name, extra in (("lqr", ()), ("softened", soft)):
        env, lqr = build(train_config("robot=leg_stand", "learner=lqr", *extra))
        lqr.bind(env)
        q_eq, v_eq = equilibrium_state(env.robot)
        q, v = q_eq.repeat(2, 1), v_eq.repeat(2, 1)
        q[:, 3] += torch.tensor([-0.08, 0.1], dtype=torch.float64)  # the ankle, leg_left_5_joint
        steps = round(5.0 / env.dt)
        first[name] = closed_loop(evaluation_env(env, 2), lqr.policy, q, v, steps,
                                  record=False).first_failure  # fmt: skip
    assert ((first["lqr"] >= 0) & (first["lqr"] < round(0.3 / env.dt))).all(), first
    assert (first["softened"] < 0).all(), first


def test_softening_fields_are_refused_with_one_line_naming_them():
    with pytest.raises(ConfigError, match="learner.prior_clip=.*null unless learner.action_off"):
        build(train_config("learner=sac", "learner.prior_clip=[1.0]"))
    with pytest.raises(ConfigError, match=r"learner.prior_gain_scale=.*a list of 3 finite"):
        build(train_config("robot=leg_balance", "learner=sac", "learner.action_offset=lqr",
                           "learner.prior_gain_scale=[0.5,1.0]"))  # fmt: skip
    with pytest.raises(ConfigError, match="learner.correction_clip=.*finite numbers > 0"):
        build(train_config("learner=lqr", "~experiment", "learner.correction_clip=[0.0]"))


def test_a_clipped_prior_is_not_exported_as_if_it_were_the_lqr():
    env, sac = build(
        train_config(
            "learner=sac",
            "learner.action_offset=lqr",
            "num_seeds=1",
            "learner.prior_gain_scale=[0.5]",
            "learner.prior_clip=[1.0]",
        )
    )
    with pytest.raises(ConfigError, match="learner.prior_clip=.*null to export"):
        sac.export_policy(0, env.tau_max)
    env, sac = build(train_config("learner=sac", "learner.action_offset=lqr", "num_seeds=1",
                                  "learner.prior_gain_scale=[0.5]"))  # fmt: skip
    policy = sac.export_policy(0, env.tau_max)  # a scaled gain is diag(g) K in the C policy
    obs = policy.example_obs()
    assert torch.allclose(policy(obs), sac.policy(obs[None])[0], rtol=0, atol=1e-9)

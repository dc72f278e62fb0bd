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

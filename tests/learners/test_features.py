"""Normalized Gaussian RBF features against hand computation."""

from __future__ import annotations

import math

import pytest
import torch

from framework.errors import ConfigError
from learners.features import RBFConfig, RBFFeatures


def test_grid_and_hand_computed_values():
    cfg = RBFConfig(num_centres=[2, 3], low=[-1.0, 0.0], high=[1.0, 2.0], size=[0.5, 2.0])
    phi = RBFFeatures(cfg)
    assert phi.num_features == 6
    assert phi.centres[0].tolist() == [-1.0, 0.0] and phi.centres[-1].tolist() == [1.0, 2.0]
    x = torch.tensor([[0.2, 0.7]], dtype=torch.float64)
    a = [
        math.exp(-((0.5 * (0.2 - cx)) ** 2 + (2.0 * (0.7 - cy)) ** 2))
        for cx in (-1.0, 1.0)
        for cy in (0.0, 1.0, 2.0)
    ]
    expected = torch.tensor([ak / sum(a) for ak in a], dtype=torch.float64)
    torch.testing.assert_close(phi(x)[0], expected, rtol=1e-14, atol=1e-15)


def test_default_size_is_inverse_spacing_and_features_are_normalized():
    phi = RBFFeatures(RBFConfig())
    assert phi.num_features == 100
    torch.testing.assert_close(phi.size, torch.tensor([9 / 0.6, 9 / 2.0], dtype=torch.float64))
    x = torch.tensor([[0.0, 0.0], [0.29, -0.9], [50.0, -80.0]], dtype=torch.float64)
    f = phi(x)
    assert torch.isfinite(f).all()  # far from every centre: no 0/0
    torch.testing.assert_close(f.sum(-1), torch.ones(3, dtype=torch.float64))


@pytest.mark.parametrize(
    "changes,field",
    [
        ({"num_centres": [1, 10]}, "num_centres"),
        ({"low": [0.3, -1.0]}, "high"),
        ({"size": [1.0, -1.0]}, "size"),
        ({"low": [0.0]}, "low"),
    ],
)
def test_bad_grids_are_refused_naming_the_field(changes, field):
    cfg = RBFConfig(**changes)
    with pytest.raises(ConfigError, match=rf"learner\.rbf\.{field}="):
        cfg.validate("learner.rbf")


def test_grid_dimension_must_match_observation():
    with pytest.raises(ConfigError, match="a list of 6 ints"):
        RBFConfig().validate("learner.rbf", obs_dim=6)


def test_separable_evaluation_equals_the_definition_on_random_grids():
    g = torch.Generator().manual_seed(0)
    for n in ([10, 10], [3, 5, 4], [7]):
        d = len(n)
        cfg = RBFConfig(num_centres=n, low=[-1.0] * d, high=[2.0] * d, size=[1.5] * d)
        phi = RBFFeatures(cfg)
        x = 4 * torch.rand(64, d, generator=g, dtype=torch.float64) - 1.5
        sq = ((x[:, None, :] - phi.centres) * phi.size).square().sum(-1)
        a = torch.exp(-sq)
        torch.testing.assert_close(phi(x), a / a.sum(-1, keepdim=True), rtol=1e-12, atol=1e-15)


def test_the_paper_learner_gets_a_grid_sized_to_a_robot_with_more_joints():
    """rbf_actor_critic's default 10×10 grid is the paper's (x, ẋ); on the acrobot (4
    observations) it becomes 5⁴ centres over the start box (centre ± half-width), and a robot
    whose grid would exceed MAX_GRID even at 2 per dimension is refused in one line."""
    import pytest

    from framework.errors import ConfigError
    from framework.starts import observation_scale
    from framework.trainer import build
    from tests.conftest import train_config

    env, learner = build(train_config("robot=acrobot", "learner=rbf_actor_critic",
                                      "eval.enabled=false"))  # fmt: skip
    grid = learner.cfg.rbf  # the learner's copy; the run's config keeps the default
    centre, scale = observation_scale(env.robot)
    assert grid.num_centres == [5, 5, 5, 5] and learner.features.num_features == 625
    assert grid.low == (centre - scale).tolist() and grid.high == (centre + scale).tolist()
    assert learner.actor_weight.shape == (1, 625, 1)
    _, paper = build(train_config("eval.enabled=false"))
    assert paper.cfg.rbf.num_centres == [10, 10] and paper.cfg.rbf.low == [-0.3, -1.0]
    with pytest.raises(ConfigError, match="learner.rbf.num_centres.*25 observations"):
        build(train_config("robot=leg_stand_3d", "learner=rbf_actor_critic",
                           "eval.enabled=false"))  # fmt: skip

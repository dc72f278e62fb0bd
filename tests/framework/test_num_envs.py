"""K robots per member (num_envs): the averaged update, K = 1 unchanged, members independent."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from framework.errors import ConfigError
from framework.trainer import build, train
from tests.conftest import train_config

ROBUST = ("learner.gamma=0.98", "learner.critic_lr=0.5", "learner.critic_lr_normalized=true",
          "learner.actor_trace=0.9", "learner.actor_lr=0.1", "learner.sigma0=2.5")  # fmt: skip


def transition(learner, obs, next_obs, reward):
    td = TensorDict({"observation": obs}, batch_size=[len(obs)])
    learner.act(td)
    td.set(("next", "observation"), next_obs)
    td.set(("next", "reward"), reward)
    td.set(("next", "terminated"), torch.zeros(len(obs), dtype=torch.bool))
    learner.update(td)
    return td


def joint(learner):
    """[w, w_a] [B, F, 1 + nu] of an RBF learner."""
    return torch.cat((learner.critic_weight.unsqueeze(-1), learner.actor_weight), -1)


@pytest.mark.parametrize("switches", [(), ROBUST], ids=["paper", "robust"])
def test_a_member_of_k_robots_moves_by_the_mean_of_their_single_robot_steps(switches):
    g = torch.Generator().manual_seed(1)
    obs = (torch.rand(2, 2, generator=g, dtype=torch.float64) - 0.5) * torch.tensor([0.4, 1.5])
    nxt = obs + 0.01
    reward = torch.tensor([0.7, 0.2], dtype=torch.float64)
    _, pooled = build(train_config("num_envs=2", *switches))
    pooled.critic_weight.normal_(generator=g)
    pooled.actor_weight.normal_(generator=g)
    w0 = joint(pooled)
    td = transition(pooled, obs, nxt, reward)
    n = td["noise"]
    steps = []
    for j in range(2):  # robot j alone, with the noise it drew and the member's weights
        _, one = build(train_config(*switches))
        one.critic_weight.copy_(w0[..., 0])
        one.actor_weight.copy_(w0[..., 1:])
        one.noise.next = lambda j=j: n[j : j + 1]
        transition(one, obs[j : j + 1], nxt[j : j + 1], reward[j : j + 1])
        steps.append(joint(one) - w0)
    expected = w0 + 0.5 * (steps[0] + steps[1])  # hand rule: the mean of the two steps
    assert torch.allclose(joint(pooled), expected, rtol=0, atol=1e-15)
    assert not torch.allclose(steps[0], steps[1])


def test_members_of_k_robots_do_not_depend_on_the_batch():
    opts = ("sim_time=2", "num_envs=3", "starts.mode=uniform", *ROBUST)
    batch = train(train_config(*opts, "seed=5", "num_seeds=2", "log.members=2"))
    alone = train(train_config(*opts, "seed=6"))
    assert torch.equal(batch.learner.critic_weight[1], alone.learner.critic_weight[0])
    assert torch.equal(batch.learner.actor_weight[1], alone.learner.actor_weight[0])
    assert torch.equal(batch.log[:, 1], alone.log[:, 0])
    assert batch.failures[1] == alone.failures[0] == len(alone.failure_steps[0])


def test_failures_and_success_count_over_a_members_k_robots():
    r = train(train_config("sim_time=3", "num_envs=4", "num_seeds=2", "starts.mode=uniform"))
    assert r.env.batch_size[0] == 8 and r.failures.shape == (2,)
    assert all(r.failures[i] == len(r.failure_steps[i]) for i in range(2))
    assert r.failures.sum() > 0


MLP_SWITCHES = ("experiment=pendulum_mlp",)
MLP_PLAIN = ("experiment=pendulum_mlp", "learner.critic_lr_normalized=false",
             "learner.critic_lr=0.01", "learner.actor_trace=0.0")  # fmt: skip


@pytest.mark.parametrize("switches", [MLP_PLAIN, MLP_SWITCHES], ids=["eq9-10", "robust"])
def test_an_mlp_member_of_k_robots_moves_by_the_mean_of_their_single_robot_steps(switches):
    """Each robot's step (normalised critic step, actor trace) as if alone; the member's mean."""
    g = torch.Generator().manual_seed(2)
    obs = (torch.rand(2, 2, generator=g, dtype=torch.float64) - 0.5) * torch.tensor([0.4, 1.5])
    nxt, reward = obs + 0.01, torch.tensor([0.7, 0.2], dtype=torch.float64)
    _, pooled = build(train_config("num_envs=2", *switches))
    for p in pooled.parameters():
        p.data.normal_(generator=g).mul_(0.3)
    w0 = [p.detach().clone() for p in pooled.parameters()]
    n = transition(pooled, obs, nxt, reward)["noise"]
    steps = []
    for j in range(2):  # robot j alone, with the noise it drew and the member's weights
        _, one = build(train_config(*switches, "num_envs=1"))
        for p, w in zip(one.parameters(), w0):
            p.data.copy_(w)
        one.noise.next = lambda j=j: n[j : j + 1]
        transition(one, obs[j : j + 1], nxt[j : j + 1], reward[j : j + 1])
        steps.append([p.detach() - w for p, w in zip(one.parameters(), w0)])
    for p, w, s0, s1 in zip(pooled.parameters(), w0, *steps):
        # hand rule: the mean, to rounding. The member's products have 2 rows, a robot's 1, which
        # MKL may round differently (on AMD EPYC it does), and the critic's δ = r + γV' − V
        # cancels: the normalised step then differs by ~6e-13 of itself there (1e-16 elsewhere)
        assert torch.allclose(p - w, 0.5 * (s0 + s1), rtol=1e-10, atol=1e-15)
    assert any(not torch.allclose(a, b) for a, b in zip(*steps))
    if pooled.cfg.actor_trace:  # each robot keeps its own trace
        z = pooled.actor_traces[0]
        assert z.shape[0] == 2 and not torch.allclose(z[0], z[1])


def test_mlp_members_of_k_robots_do_not_depend_on_the_batch():
    opts = ("experiment=pendulum_mlp", "sim_time=1", "num_envs=3", "starts.mode=uniform",
            "eval.enabled=false")  # fmt: skip
    batch = train(train_config(*opts, "seed=5", "num_seeds=2", "log.members=2"))
    alone = train(train_config(*opts, "seed=6"))
    for pb, pa in zip(batch.learner.parameters(), alone.learner.parameters()):
        assert torch.equal(pb[1], pa[0])
    assert torch.equal(batch.log[:, 1], alone.log[:, 0])


def test_learners_that_do_not_pool_robots_refuse_num_envs():
    with pytest.raises(ConfigError):
        build(train_config("num_envs=0"))

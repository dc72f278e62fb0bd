"""K robots per member (num_envs): the averaged update, K = 1 unchanged, members independent."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from tensordict import TensorDict

from framework.errors import ConfigError
from framework.learner import LEARNERS, EnvInfo, Learner, LearnerConfig
from framework.run_result import log_columns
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
        _, one = build(train_config("learner.kernel=torch", *switches))  # the pooled one's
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
    assert batch.failures[1] == alone.failures[0]
    assert batch.failure_steps[1] == alone.failure_steps[0]


class FailureRecorder:
    """A trainer monitor called every step: each robot's x_{k+1} (before any re-initialisation)
    and the failure flag the env gave it."""

    every = 1

    def __init__(self):
        self.next_observation, self.failed = [], []

    def record(self, k, td, failures, failure_steps, stats) -> None:
        """Keep step k's rows [B·K] (row b·K + j: member b's robot j)."""
        self.next_observation.append(td["next", "observation"].clone())
        self.failed.append(td["next", "terminated"].clone())


B, K = 3, 4
PUSHED_LQR = ("learner=lqr", "~experiment", "starts.mode=uniform", "pushes.rate=1",
              "pushes.size=[2.0]", "sim_time=2", "seed=3", f"num_seeds={B}", f"num_envs={K}",
              f"log.members={B}")  # fmt: skip
"""The LQR under random pushes (it learns nothing, so each robot's failures are the pushes'):
with seed 3 member 0's robot 0 fails only in the first half, its robot 3 in the last; member
2's robots fail only in the first half."""


@pytest.fixture(scope="module")
def pushed_lqr():
    """The run, with each robot's failures [steps, B, K] recounted by the robot's own rule
    on the states it reached, and the env's failure flags [steps, B, K]."""
    recorder = FailureRecorder()
    r = train(train_config(*PUSHED_LQR), monitor=recorder)
    x = torch.stack(recorder.next_observation)  # [steps, B·K, 2]: the pendulum's (x, ẋ)
    failed = r.env.robot.failure(x[..., :1].reshape(-1, 1), x[..., 1:].reshape(-1, 1))
    return r, failed.view(-1, B, K), torch.stack(recorder.failed).view(-1, B, K)


def test_a_members_failures_are_those_of_its_k_robots(pushed_lqr):
    r, failed, flagged = pushed_lqr
    assert torch.equal(failed, flagged) and r.env.batch_size[0] == B * K
    assert failed.any(0).sum() >= 4  # several robots fail
    for i in range(B):
        steps = [k for k, j in failed[:, i].nonzero().tolist()]  # one entry per failed robot
        assert r.failure_steps[i] == steps and r.failures[i] == len(steps)
    logged = r.log[:, :, log_columns(r.env).index("failure")]  # each member's robot 0
    assert torch.equal(logged.bool(), failed[:, :, 0])


def test_robots_that_fail_together_each_count():
    """K robots from one start under the same deterministic law fail at the same steps: the
    member counts K failures at each, K times those of one robot alone."""
    point = ("learner=lqr", "~experiment", "starts.mode=uniform", "starts.low=[0.25,1.0]",
             "starts.high=[0.25,1.0]", "sim_time=1", "num_seeds=2")  # fmt: skip
    alone = train(train_config(*point, "num_envs=1"))
    together = train(train_config(*point, "num_envs=4"))
    robot = alone.failure_steps[0]
    assert len(robot) > 1 and alone.failure_steps[1] == robot
    for i in range(2):
        assert together.failure_steps[i] == [k for k in robot for _ in range(4)]
        assert together.failures[i] == 4 * len(robot)


def test_a_member_succeeds_iff_none_of_its_k_robots_fails_in_the_last_half(pushed_lqr):
    r, failed, _ = pushed_lqr
    steps = r.cfg.steps
    late = 2 * (torch.arange(steps) + 1) >= steps  # x_{k+1} at (k + 1)·dt ≥ sim_time / 2
    late_robots = failed[late].any(0)  # [B, K]
    assert r.success() == [not late_robots[i].any().item() for i in range(B)]
    # the cases the rule separates: a member whose robot 0 fails only early but another of its
    # robots late fails; one whose robots fail only early succeeds
    assert not r.success()[0] and failed[~late, 0, 0].any() and not late_robots[0, 0]
    assert late_robots[0, 1:].any()
    assert r.success()[2] and failed[:, 2].any()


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


def test_the_config_refuses_fewer_than_one_robot_per_member():
    with pytest.raises(ConfigError) as refused:
        train_config("num_envs=0")
    assert (refused.value.field, refused.value.value) == ("num_envs", 0)


def test_the_learner_base_class_refuses_num_envs_unless_it_pools_robots():
    """Learner.__init__'s refusal, reached directly (the config allows any K ≥ 1)."""
    info = EnvInfo(batch_size=1, obs_dim=2, action_dim=1, action_max=torch.ones(1), dt=0.01,
                   reinit_observation=torch.zeros(2, 2), seeds=[0], num_envs=2)  # fmt: skip
    with pytest.raises(ConfigError) as refused:
        Learner(LearnerConfig(name="one_robot"), info)
    assert (refused.value.field, refused.value.value) == ("num_envs", 2)
    assert refused.value.allowed.startswith("1 for learner=one_robot")
    Learner(LearnerConfig(name="one_robot"), dataclasses.replace(info, num_envs=1))
    Pooling = type("Pooling", (Learner,), {"pools_envs": True})
    assert Pooling(LearnerConfig(name="pooling"), info).env_info.num_envs == 2


NOT_POOLING = [name for name in LEARNERS.names() if not LEARNERS.get(name).pools_envs]


@pytest.mark.parametrize("name", NOT_POOLING)
def test_learners_that_do_not_pool_robots_refuse_num_envs(name):
    """Learner.__init__'s refusal: the config allows any K ≥ 1, the learner only K = 1."""
    _, one = build(train_config(f"learner={name}", "~experiment"))
    info = one.env_info
    two = dataclasses.replace(info, num_envs=2,
                              reinit_observation=info.reinit_observation.repeat(2, 1))  # fmt: skip
    with pytest.raises(ConfigError) as refused:
        type(one)(one.cfg, two)
    assert (refused.value.field, refused.value.value) == ("num_envs", 2)
    assert f"1 for learner={name}" in refused.value.allowed
    with pytest.raises(ConfigError, match=f"^num_envs=2 is invalid; allowed: 1 for learner={name}"):
        build(train_config(f"learner={name}", "~experiment", "num_envs=2"))

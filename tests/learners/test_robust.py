"""Learner switches beyond the paper (experiment=pendulum_robust), by hand; defaults = paper."""

from __future__ import annotations

import dataclasses
import math
from copy import deepcopy

import pytest
import torch
from tensordict import TensorDict

from framework.errors import ConfigError
from framework.learner import EnvInfo
from framework.trainer import train
from learners import rbf_fused
from learners.noise import NoiseTable, OUNoise
from learners.rbf_actor_critic import RBFActorCritic, RBFActorCriticConfig
from tests.conftest import train_config

F64 = torch.float64


def env_info(b=1, seeds=None):
    return EnvInfo(
        batch_size=b, obs_dim=2, action_dim=1, action_max=torch.tensor([5.0]),
        reinit_observation=torch.tensor([[0.011, 0.001]] * b, dtype=F64),
        dt=0.01, seeds=seeds or list(range(b)),
    )  # fmt: skip


def transition(learner, obs, next_obs, reward, failed=False, truncated=None):
    """act on obs, then update on (obs → next_obs, reward, failed[, truncated]); returns the
    td."""
    td = learner.act(TensorDict({"observation": torch.tensor([obs], dtype=F64)}, batch_size=[1]))
    td.set(("next", "observation"), torch.tensor([next_obs], dtype=F64))
    td.set(("next", "reward"), torch.tensor([reward], dtype=F64))
    td.set(("next", "terminated"), torch.tensor([failed]))
    if truncated is not None:
        td.set(("next", "truncated"), torch.tensor([truncated]))
    return learner.update(td)


def test_new_switches_default_to_the_paper():
    cfg = RBFActorCriticConfig()
    assert not cfg.actor_tanh_gradient and not cfg.critic_lr_normalized
    assert cfg.actor_trace == cfg.critic_trace == cfg.noise_time_constant == 0.0
    learner = RBFActorCritic(cfg, env_info())
    assert type(learner.noise) is NoiseTable
    assert not hasattr(learner, "actor_trace") and not hasattr(learner, "critic_trace")


def test_ou_noise_by_hand_and_batch_independent():
    a = math.exp(-0.01 / 0.05)
    eps = NoiseTable([7], 1, chunk=4)
    ou = OUNoise([7], 1, a, chunk=4)
    e = torch.stack([eps.next().clone() for _ in range(10)])[:, 0, 0]
    n = torch.stack([ou.next() for _ in range(10)])[:, 0, 0]
    expected = [e[0].item()]
    for k in range(1, 10):
        expected.append(a * expected[-1] + math.sqrt(1 - a * a) * e[k].item())
    torch.testing.assert_close(n, torch.tensor(expected, dtype=F64), rtol=0, atol=1e-15)
    batch = OUNoise([5, 6, 7], 1, a, chunk=4)
    b = torch.stack([batch.next() for _ in range(10)])[:, 2, 0]
    assert torch.equal(b, n)


def test_ou_noise_state_round_trips():
    ou = OUNoise([3], 1, 0.9, chunk=4)
    for _ in range(6):
        ou.next()
    state = ou.get_extra_state()
    ahead = [ou.next() for _ in range(5)]
    fresh = OUNoise([3], 1, 0.9, chunk=4)
    fresh.set_extra_state(state)
    assert all(torch.equal(x, fresh.next()) for x in ahead)


def test_normalized_critic_step_removes_the_fraction_eta_of_delta():
    cfg = RBFActorCriticConfig(critic_lr_normalized=True, critic_lr=0.5)
    learner = RBFActorCritic(cfg, env_info())
    obs, nxt = [0.011, 0.001], [0.02, 0.5]
    transition(learner, obs, nxt, 0.9)
    phi = learner.features(torch.tensor([obs], dtype=F64))
    psi = phi - 0.8 * learner.features(torch.tensor([nxt], dtype=F64))
    torch.testing.assert_close(learner.critic_weight, 0.5 * 0.9 * psi / psi.square().sum())
    # the same transition again: δ is now (1 − η)·0.9
    delta_after = 0.9 - (psi * learner.critic_weight).sum()
    assert abs(delta_after.item() - 0.45) < 1e-12


def test_tanh_gradient_scales_the_actor_step_by_u_max_sech2():
    cfg = RBFActorCriticConfig(actor_tanh_gradient=True)
    learner = RBFActorCritic(cfg, env_info())
    learner.actor_weight.fill_(0.3)  # A = φᵀw_a = 0.3 (Σφ = 1)
    td = transition(learner, [0.011, 0.001], [0.02, 0.5], 0.9)
    phi, n = td["features"], td["noise"].item()
    delta = td["td_error"].item()
    assert abs(delta - 0.9) < 1e-15  # critic weights still 0
    factor = 5.0 * (1 - math.tanh(0.3) ** 2)
    torch.testing.assert_close(
        learner.actor_weight[..., 0], 0.3 + 0.9 * delta * n * factor * phi, rtol=0, atol=1e-14
    )


def test_actor_trace_by_hand_and_reset_at_failure():
    cfg = RBFActorCriticConfig(actor_trace=0.5)
    learner = RBFActorCritic(cfg, env_info())
    td1 = transition(learner, [0.011, 0.001], [0.02, 0.5], 0.9)
    phi1, n1, d1 = td1["features"].clone(), td1["noise"].item(), td1["td_error"].item()
    w1 = learner.actor_weight[..., 0].clone()
    torch.testing.assert_close(w1, 0.9 * d1 * n1 * phi1, rtol=0, atol=1e-15)
    td2 = transition(learner, [0.02, 0.5], [0.03, 0.6], 0.8)
    phi2, n2, d2 = td2["features"].clone(), td2["noise"].item(), td2["td_error"].item()
    z2 = 0.8 * 0.5 * n1 * phi1 + n2 * phi2  # z ← γλz + n φ
    torch.testing.assert_close(learner.actor_weight[..., 0], w1 + 0.9 * d2 * z2, atol=1e-14, rtol=0)
    torch.testing.assert_close(learner.actor_trace[..., 0], z2, atol=1e-15, rtol=0)
    transition(learner, [0.03, 0.6], [0.31, 0.7], 0.0, failed=True)
    assert torch.count_nonzero(learner.actor_trace) == 0


@pytest.mark.parametrize("kernel", ["torch", "fused"])
def test_traces_are_cut_at_a_truncation_and_kept_without_one(kernel):
    # a time limit or starts.every restarts the robot: its trajectory ends there as at a failure
    if kernel == "fused" and not rbf_fused.available():
        pytest.skip("the fused kernel is not built")
    cfg = RBFActorCriticConfig(actor_trace=0.5, critic_trace=0.5, kernel=kernel)
    learner = RBFActorCritic(cfg, env_info())
    assert learner.kernel == kernel
    transition(learner, [0.011, 0.001], [0.02, 0.5], 0.9, truncated=False)
    assert learner.actor_trace.any() and learner.critic_trace.any()  # kept on
    transition(learner, [0.02, 0.5], [0.03, 0.6], 0.8, truncated=True)
    assert not learner.actor_trace.any() and not learner.critic_trace.any()


def test_critic_trace_by_hand():
    cfg = RBFActorCriticConfig(critic_trace=0.5)
    learner = RBFActorCritic(cfg, env_info())
    x0, x1, x2 = [0.011, 0.001], [0.02, 0.5], [0.03, 0.6]
    f = [learner.features(torch.tensor([x], dtype=F64)) for x in (x0, x1, x2)]
    psi1, psi2 = f[0] - 0.8 * f[1], f[1] - 0.8 * f[2]
    transition(learner, x0, x1, 0.9)
    w1 = 0.6 * 0.9 * psi1
    torch.testing.assert_close(learner.critic_weight, w1)
    d2 = transition(learner, x1, x2, 0.8)["td_error"].item()
    assert abs(d2 - (0.8 - (psi2 * w1).sum().item())) < 1e-14
    torch.testing.assert_close(learner.critic_weight, w1 + 0.6 * d2 * (0.4 * psi1 + psi2))


@pytest.mark.parametrize(
    "changes",
    [
        {"actor_trace": -0.1},
        {"critic_trace": 1.5},
        {"noise_time_constant": -1.0},
        {"noise_time_constant": 0.1, "noise_hold_steps": 2},
        {"critic_lr_normalized": True, "critic_lr": 2.0},
    ],
)
def test_invalid_switches_are_refused(changes):
    with pytest.raises(ConfigError):
        dataclasses.replace(RBFActorCriticConfig(), **changes).validate(2)


def test_robust_preset_keeps_the_papers_task():
    paper = train_config("experiment=paper_pendulum")
    robust = train_config("experiment=pendulum_robust")
    assert robust.robot == paper.robot  # pendulum, reward, failure |x| ≥ 0.3, re-init
    assert (robust.sim_time, robust.env) == (paper.sim_time, paper.env)
    assert robust.learner.u_max == paper.learner.u_max == 5.0
    assert robust.learner.rbf == paper.learner.rbf
    assert robust.learner.actor_trace > 0 and robust.learner.critic_lr_normalized


def test_robust_batch_member_equals_a_run_of_its_seed_alone():
    over = ("experiment=pendulum_robust", "sim_time=2", "learner.noise_time_constant=0.05")
    batch = train(train_config(*over, "seed=3", "num_seeds=3", "log.members=3"))
    for i in range(3):
        alone = train(train_config(*over, f"seed={3 + i}"))
        assert alone.failure_steps[0] == batch.failure_steps[i]
        assert torch.equal(alone.log[:, 0], batch.log[:, i])
        assert torch.equal(alone.learner.critic_weight[0], batch.learner.critic_weight[i])
        assert torch.equal(alone.learner.actor_weight[0], batch.learner.actor_weight[i])


def test_robust_run_resumes_bit_for_bit():
    over = ("experiment=pendulum_robust", "sim_time=3", "num_seeds=2", "checkpoint_every=150")
    over += ("learner.noise_time_constant=0.05", "learner.critic_trace=0.3")
    checkpoints = []
    full = train(train_config(*over), on_checkpoint=lambda c: checkpoints.append(deepcopy(c)))
    resumed = train(train_config(*over), resume=checkpoints[0])
    assert full.failure_steps == resumed.failure_steps
    assert torch.equal(full.learner.critic_weight, resumed.learner.critic_weight)
    assert torch.equal(full.learner.actor_weight, resumed.learner.actor_weight)
    assert torch.equal(full.learner.actor_trace, resumed.learner.actor_trace)

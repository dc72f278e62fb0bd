"""SAC from TorchRL's parts: its loss is SACLoss's, members are independent, resume is exact."""

from __future__ import annotations

import copy

import pytest
import torch
from tensordict import TensorDict

from framework.errors import ConfigError
from framework.trainer import build, train
from tests.conftest import train_config

SAC = ("learner=sac", "robot.task=swingup", "env.dt=0.05", "learner.warmup_steps=8",
       "learner.batch_size=16", "learner.hidden=[16,16]", "learner.curve_every=4",
       "eval.enabled=false")  # fmt: skip


def batch(b: int, mb: int, g: torch.Generator) -> TensorDict:
    f64 = torch.float64
    obs = lambda: torch.randn(b, mb, 3, generator=g, dtype=f64)  # noqa: E731
    return TensorDict({
        "observation": obs(), "action": (torch.rand(b, mb, 1, generator=g, dtype=f64) - 0.5) * 8,
        ("next", "observation"): obs(), ("next", "reward"): torch.rand(b, mb, generator=g,
                                                                          dtype=f64),
        ("next", "terminated"): torch.zeros(b, mb, dtype=torch.bool),
        ("next", "done"): torch.zeros(b, mb, dtype=torch.bool),
    }, batch_size=[b, mb])  # fmt: skip


def member(p: torch.Tensor, i: int) -> torch.Tensor:
    """Member i's part of a parameter: the Q-nets' are [2, B, …] (4 dims), the others [B, …]."""
    return p[:, i] if p.dim() == 4 else p[i]


def test_the_loss_is_sac_loss_on_torchrls_own_draws():
    # one member: its per-member α [1, 1] and ε from its own generator against TorchRL's
    # scalar-α arithmetic on the ε torch's global generator gives
    env, sac = build(train_config(*SAC))
    sac.bind(env)
    g = torch.Generator().manual_seed(5)
    with torch.no_grad():
        for p in sac.params:
            p.normal_(generator=g).mul_(0.3)
    data = batch(1, 32, g)
    sac.loss_noise[0].manual_seed(11)
    ours = sac.loss(data.clone())
    sac.actor.module[-1].distribution_kwargs["noise"] = None  # TanhNormal's own draw
    torch.manual_seed(11)
    theirs = sac.loss(data.clone())
    for key in ("loss_actor", "loss_qvalue", "loss_alpha"):
        assert torch.allclose(ours[key], theirs[key], rtol=1e-12, atol=1e-12), key
    assert ours["loss_qvalue"].shape == (1, 32)


def test_a_member_learns_the_same_in_a_batch_as_alone():
    # three members, bit for bit (at B = 20 and the default sizes, 1e-16 apart after 40 updates)
    opts = (*SAC, "sim_time=4", "num_envs=2", "log.members=3")
    batch = train(train_config(*opts, "seed=3", "num_seeds=3"))
    alone = train(train_config(*opts, "seed=4"))
    assert batch.learner.updates == alone.learner.updates > 0
    for p_b, p_a in zip(batch.learner.params, alone.learner.params):
        assert torch.equal(member(p_b, 1), member(p_a, 0))
    assert torch.equal(batch.log[:, 1], alone.log[:, 0])


def test_a_resumed_run_equals_the_uninterrupted_one_with_its_replay_buffer():
    cfg = train_config(*SAC, "sim_time=3", "num_seeds=2", "checkpoint_every=25")
    saved = []
    full = train(cfg, on_checkpoint=lambda c: saved.append(copy.deepcopy(c)))
    resumed = train(cfg, resume=saved[0])
    assert saved[0]["step"] == 25 and full.learner.updates > 25 - 8
    assert torch.equal(full.log[25:], resumed.log[25:])
    for a, b in zip(full.learner.params, resumed.learner.params):
        assert torch.equal(a, b)
    curves, again = full.learner.learning_curves(), resumed.learner.learning_curves()
    assert curves.keys() == again.keys() and all(torch.equal(curves[k], again[k]) for k in curves)


def test_the_deterministic_policy_is_the_mean_action_and_exports_as_it_is():
    env, sac = build(train_config(*SAC, "num_seeds=2"))
    sac.bind(env)
    g = torch.Generator().manual_seed(2)
    with torch.no_grad():
        sac.actor_net.weights[-1].normal_(generator=g)
    obs = torch.randn(2, 6, 3, generator=g, dtype=torch.float64)
    u = sac.policy(obs)
    dist = sac.actor.get_dist(TensorDict({"observation": obs}, batch_size=[2, 6]))
    assert torch.allclose(u, dist.deterministic_sample, rtol=1e-12, atol=1e-12)
    exported = sac.export_policy(1, torch.tensor([5.0], dtype=torch.float64))
    assert torch.allclose(exported(obs[1]), u[1], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("field, value, allowed", [
    ("tau", "0", "0 < value ≤ 1"), ("tau", "1.5", "0 < value ≤ 1"),
    ("gamma", "1.0", "0 < value < 1"), ("replay_ratio", "0", "> 0"),
    ("buffer_size", "8", "≥ learner.batch_size"),
])  # fmt: skip
def test_bad_sac_fields_are_refused_naming_the_field(field, value, allowed):
    with pytest.raises(ConfigError, match=f"learner.{field}=.*{allowed}"):
        build(train_config(*SAC, f"learner.{field}={value}"))


def test_a_residual_on_the_energy_reference_adds_the_references_torque():
    from framework.control.energy import EnergySwingUp

    env, sac = build(train_config(*SAC, "learner.action_offset=reference", "num_seeds=2"))
    sac.bind(env)
    sac.steps = sac.cfg.warmup_steps  # past the warm-up: the actor's own draws
    g = torch.Generator().manual_seed(3)
    q = (torch.rand(2, 1, generator=g, dtype=torch.float64) * 2 - 1) * torch.pi
    obs = env.robot.observation(q, torch.randn(2, 1, generator=g, dtype=torch.float64))
    td = sac.act(TensorDict({"observation": obs}, batch_size=[2]))
    reference = EnergySwingUp(env.robot, env.dt)(obs)
    limit = env.tau_max
    assert torch.equal(td["action"], (td["sac_action"] + reference).clamp(-limit, limit))
    mean = sac.u_max * torch.tanh(sac._loc_scale(obs[:, None])[0]) + reference[:, None]
    assert torch.equal(sac.policy(obs[:, None]), mean.clamp(-limit, limit))
    with pytest.raises(ConfigError, match="learner.action_offset='reference' is invalid"):
        sac.export_policy(0, env.tau_max)


def test_a_residual_on_the_reference_is_refused_on_a_balance_task():
    cfg = train_config("learner=sac", "learner.action_offset=reference", "eval.enabled=false")
    with pytest.raises(ConfigError, match="robot.task='balance' is invalid; allowed: swingup"):
        build(cfg)


def test_after_explore_until_the_mean_action_acts_and_nothing_is_learnt():
    opts = ("learner=sac", "learner.warmup_steps=8", "learner.batch_size=16",
            "learner.hidden=[16,16]", "eval.enabled=false", "log.members=1")  # fmt: skip
    r = train(train_config(*opts, "sim_time=0.64", "learner.explore_until=0.5"))
    half = train(train_config(*opts, "sim_time=0.32"))
    sac = r.learner
    assert sac.steps == 32 and sac.updates == half.learner.updates > 0 and not sac.exploring
    for a, b in zip(sac.params, half.learner.params):  # the weights learnt in the first half
        assert torch.equal(a, b)
    assert torch.equal(r.log[:32], half.log[:32])
    x = r.log[32:, 0, :2]  # the deployed half: u = the mean action at x, σ = 0
    assert torch.allclose(r.log[32:, 0, 2:3], sac.policy(x[None])[0], rtol=0, atol=1e-12)
    assert (r.log[32:, 0, 5] == 0).all()  # noise_std


@pytest.mark.parametrize("offset", ["equilibrium", "lqr"])
def test_an_action_offset_adds_the_holding_torque_or_the_lqr_law(offset):
    from framework.control.linearize import equilibrium
    from learners.residual import LQROffset

    cfg = train_config("robot=leg_balance", "learner=sac", "learner.hidden=[8]",
                       f"learner.action_offset={offset}", "num_seeds=2")  # fmt: skip
    env, sac = build(cfg)
    sac.bind(env)
    g = torch.Generator().manual_seed(4)
    with torch.no_grad():
        sac.actor_net.weights[-1].normal_(generator=g)
    x_eq = torch.cat((env.q_init[:1], env.v_init[:1]), -1)
    obs = x_eq + 0.02 * torch.randn(2, 5, x_eq.shape[-1], generator=g, dtype=torch.float64)
    base = torch.as_tensor(equilibrium(env.robot).tau, dtype=torch.float64)
    if offset == "lqr":
        base = LQROffset(env.robot, env.dt)(obs)
    mean = sac.u_max * torch.tanh(sac._loc_scale(obs)[0]) + base
    limit = env.tau_max
    assert torch.equal(sac.policy(obs), mean.clamp(-limit, limit))
    exported = sac.export_policy(1, limit)
    assert torch.allclose(exported(obs[1]), sac.policy(obs)[1], rtol=1e-12, atol=1e-12)

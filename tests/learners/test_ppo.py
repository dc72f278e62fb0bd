"""PPO from TorchRL's parts: the clipped objective by hand, member independence, exact resume."""

from __future__ import annotations

import copy

import pytest
import torch
from tensordict import TensorDict
from torchrl.objectives import ClipPPOLoss

from framework.errors import ConfigError
from framework.trainer import build, train
from learners.mlp import MemberScale
from learners.ppo import LOSS_KEYS
from tests.conftest import train_config

PPO = ("experiment=pendulum_ppo", "num_envs=4", "learner.rollout_steps=16",
       "learner.minibatch_size=32", "learner.epochs=2")  # fmt: skip


def test_the_loss_is_the_clipped_surrogate_and_the_value_error_computed_by_hand():
    _, ppo = build(train_config(*PPO, "num_seeds=2"))
    g = torch.Generator().manual_seed(0)
    b, m = 2, 32
    obs = (torch.rand(b, m, 2, generator=g, dtype=torch.float64) - 0.5) * 0.4
    action = (torch.rand(b, m, 1, generator=g, dtype=torch.float64) - 0.5) * 8
    old_logp = -torch.rand(b, m, generator=g, dtype=torch.float64)
    adv = torch.randn(b, m, 1, generator=g, dtype=torch.float64)
    target = torch.randn(b, m, 1, generator=g, dtype=torch.float64)
    batch = TensorDict({"observation": obs, "action": action, "action_log_prob": old_logp,
                        "advantage": adv, "value_target": target}, batch_size=[b, m])  # fmt: skip
    losses = ppo.loss(batch.clone())
    dist, _ = ppo._dist(obs)
    log_ratio = (dist.log_prob(action) - old_logp).unsqueeze(-1)
    # the clip in log space, on TorchRL's bounds log1p(∓ε) of its float32 ε buffer
    eps = torch.tensor(0.2)
    clipped = log_ratio.clamp((-eps).log1p(), eps.log1p()).exp()
    surrogate = torch.minimum(log_ratio.exp() * adv, clipped * adv)
    # reduction none: each member's row's term [B, mb]; the learner takes their mean
    assert losses["loss_objective"].shape == (b, m)
    assert torch.allclose(losses["loss_objective"], -surrogate.squeeze(-1), rtol=1e-12, atol=0)
    value = ppo.critic(TensorDict({"observation": obs}, batch_size=[b, m]))["state_value"]
    critic = 0.5 * ((value - target) ** 2).squeeze(-1)  # l2 loss × critic_coef 0.5
    assert torch.allclose(losses["loss_critic"], critic, rtol=1e-12, atol=0)


@pytest.mark.parametrize("entropy", ["0", "0.01"])
def test_a_member_learns_the_same_in_a_batch_as_alone(entropy):
    opts = (*PPO, "sim_time=0.7", "log.members=2", f"learner.entropy_coef={entropy}")
    batch = train(train_config(*opts, "seed=3", "num_seeds=2"))
    alone = train(train_config(*opts, "seed=4"))
    for p_b, p_a in zip(batch.learner.params, alone.learner.params):
        assert torch.allclose(p_b[1], p_a[0], rtol=0, atol=1e-12)
    assert batch.learner.last_losses  # it did learn (≥ 4 rollouts of 16 steps)
    assert torch.allclose(batch.log[:, 1], alone.log[:, 0], rtol=0, atol=1e-9)


FREE_SCALE = ("learner.state_dependent_scale=false", "learner.anneal_lr=true")
ENTROPY = ("learner.entropy_coef=0.01",)


@pytest.mark.parametrize("switches", [(), FREE_SCALE, ENTROPY],
                         ids=["state-scale", "free-scale-anneal", "entropy"])  # fmt: skip
def test_a_resumed_run_equals_the_uninterrupted_one(switches):
    cfg = train_config(*PPO, *switches, "sim_time=0.6", "checkpoint_every=25")  # mid-rollout
    saved = []  # a checkpoint holds live tensors (pinrl-train writes it to disk at once): copy
    full = train(cfg, on_checkpoint=lambda c: saved.append(copy.deepcopy(c)))
    resumed = train(cfg, resume=saved[0])
    assert saved[0]["step"] == 25
    assert torch.equal(full.log[25:], resumed.log[25:])  # the rows it wrote (in memory)
    for a, b in zip(full.learner.params, resumed.learner.params):
        assert torch.equal(a, b)
    curves, again = full.learner.learning_curves(), resumed.learner.learning_curves()
    assert curves.keys() == again.keys() and all(torch.equal(curves[k], again[k]) for k in curves)


def test_the_per_step_normalisation_is_observation_norms():
    _, ppo = build(train_config(*PPO, "num_seeds=2"))
    g = torch.Generator().manual_seed(1)
    with torch.no_grad():
        ppo.norm.loc.copy_(torch.randn(2, generator=g, dtype=torch.float64))
        ppo.norm.scale.copy_(torch.rand(2, generator=g, dtype=torch.float64) + 0.1)
    x = torch.randn(2, 4, 2, generator=g, dtype=torch.float64)
    out = ppo.norm(TensorDict({"observation": x}, batch_size=[2, 4]))["observation_norm"]
    assert torch.equal(ppo._normalise(x), out)
    assert torch.allclose(out, (x - ppo.norm.loc) / ppo.norm.scale, rtol=1e-12, atol=0)


@pytest.mark.parametrize("u_max", [1.0, 2.5])
def test_the_entropy_bonus_is_clip_ppo_loss_estimate_on_a_given_noise(u_max):
    _, ppo = build(train_config(*PPO, "num_seeds=2", f"learner.u_max=[{u_max}]"))
    g = torch.Generator().manual_seed(2)
    with torch.no_grad():
        ppo.actor_net.weights[-1].normal_(generator=g)  # loc and scale depend on x
    obs = torch.randn(2, 8, 2, generator=g, dtype=torch.float64) * 0.3
    batch = TensorDict({"observation": obs, "action": torch.zeros(2, 8, 1, dtype=torch.float64),
                        "action_log_prob": torch.zeros(2, 8, dtype=torch.float64),
                        "advantage": torch.zeros(2, 8, 1, dtype=torch.float64),
                        "value_target": torch.zeros(2, 8, 1, dtype=torch.float64)},
                       batch_size=[2, 8])  # fmt: skip
    theirs = ClipPPOLoss(ppo.actor, ppo.critic, entropy_bonus=True, entropy_coeff=1.0,
                         reduction="none")  # fmt: skip
    torch.manual_seed(3)  # TorchRL draws ε [1, 2, 8, 1] from the global generator
    expected = -theirs(batch.clone())["loss_entropy"]
    eps = torch.randn(1, 2, 8, 1, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    assert torch.allclose(ppo._entropy_estimate(batch, eps[0]), expected, rtol=1e-12, atol=1e-12)


def test_the_old_log_prob_is_the_act_time_tanh_normals():
    env, ppo = build(train_config(*PPO, "num_seeds=2", "learner.rollout_steps=1000"))
    per_step = []  # TanhNormal(loc(x), scale(x)).log_prob(a) as each step acted
    real_update = ppo.update

    def update(td):
        dist, _ = ppo._dist(td["observation"].view(2, 4, -1))
        per_step.append(dist.log_prob(td["ppo_action"].view(2, 4, -1)))
        return real_update(td)

    ppo.update = update
    _rollout(ppo, env, 20)  # 20 of 1000 steps: the rollout's weights throughout
    batched = ppo._learning_batch()["action_log_prob"][:, :, :20]
    assert torch.allclose(batched, torch.stack(per_step, -1), rtol=1e-12, atol=1e-12)


def test_a_state_independent_scale_is_one_learned_sigma_per_member_and_joint():
    _, ppo = build(train_config(*PPO, *FREE_SCALE, "num_seeds=2"))
    obs = torch.tensor([[[0.1, 0.0], [0.0, 0.5]], [[0.2, -0.3], [0.0, 0.0]]], dtype=torch.float64)
    with torch.no_grad():
        ppo.actor_net.weights[-1].normal_()  # loc depends on x
        scale_of = next(m for m in ppo.modules() if isinstance(m, MemberScale))
        scale_of.scale.copy_(torch.tensor([[0.0], [1.0]]))
    dist, td = ppo._dist(obs)
    scale = td["scale"]
    assert torch.allclose(scale[0], torch.full_like(scale[0], 0.5))  # init_std at 0
    assert torch.allclose(scale[1], torch.full_like(scale[1], scale[1, 0, 0].item()))
    assert scale[1, 0, 0] > 0.5 and not torch.allclose(td["loc"][0, 0], td["loc"][0, 1])


def test_an_annealed_learning_rate_falls_linearly_to_zero_over_the_run():
    r = train(train_config(*PPO, *FREE_SCALE, "sim_time=0.64", "eval.enabled=false"))
    n = r.learner.total_rollouts  # 64 steps / 16 per rollout
    assert n == 4 and r.learner.rollouts == 4
    assert r.learner.optimizer.param_groups[0]["lr"] == pytest.approx(1e-3 * (1 - 3 / 4))
    curves = r.learner.learning_curves()
    assert curves["step"][:, 0].tolist() == [16.0, 32.0, 48.0, 64.0]
    assert torch.isfinite(curves["loss_critic"]).all() and (curves["scale"] > 0).all()


def test_after_explore_until_the_mean_action_acts_and_nothing_is_learnt():
    opts = (*PPO, "sim_time=0.64", "eval.enabled=false", "log.members=1")
    r = train(train_config(*opts, "learner.explore_until=0.5"))
    half = train(train_config(*PPO, "sim_time=0.32", "eval.enabled=false", "log.members=1"))
    ppo = r.learner
    assert ppo.steps == 32 and ppo.rollouts == 2 and not ppo.exploring
    for a, b in zip(ppo.params, half.learner.params):  # the weights learnt in the first half
        assert torch.equal(a, b)
    cols = r.log.shape[-1]
    assert torch.equal(r.log[:32], half.log[:32]) and cols == half.log.shape[-1]
    x = r.log[32:, 0, :2]  # the deployed half: u = the mean action at x, σ = 0
    u = ppo.policy(x[None])[0]
    assert torch.allclose(r.log[32:, 0, 2:3], u, rtol=0, atol=1e-12)
    assert (r.log[32:, 0, 5] == 0).all()  # noise_std


def test_a_run_draws_the_learning_curves(tmp_path):
    from framework.plots import learning_figure

    r = train(train_config(*PPO, "sim_time=0.64", "eval.enabled=false"))
    path = learning_figure(r, tmp_path / "fig10_learning.png")
    assert path.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    "override,field",
    [
        ("learner.clip_epsilon=0", "learner.clip_epsilon"),
        ("learner.lmbda=1.5", "learner.lmbda"),
        ("learner.gamma=0", "learner.gamma"),
        ("learner.minibatch_size=100", "learner.minibatch_size"),
        ("learner.epochs=0", "learner.epochs"),
        ("learner.explore_until=0", "learner.explore_until"),
        ("learner.explore_until=1.5", "learner.explore_until"),
    ],
)
def test_bad_ppo_fields_are_refused_naming_the_field(override, field):
    with pytest.raises(ConfigError) as exc:
        build(train_config(*PPO, override))
    assert exc.value.field == field


@pytest.mark.parametrize("offset", ["none", "lqr"])
def test_exported_c_controller_equals_the_ppo_mean_action(tmp_path, offset):
    from framework.outputs import write_run
    from framework.tools import export
    from framework.tools.loaded_run import load_run, member_policy
    from tests.framework.test_export import load_c_policy

    opts = (*PPO, "sim_time=0.5", "log.figures=false", f"learner.action_offset={offset}")
    result = train(train_config(*opts))
    write_run(result, tmp_path / "run", {"robot": "pendulum", "learner": "ppo"})
    out = tmp_path / "export"
    assert export.main([str(tmp_path / "run"), "--format", "c", "--out", str(out)]) == 0
    g = torch.Generator().manual_seed(1)
    states = (torch.rand(200, 2, generator=g, dtype=torch.float64) - 0.5) * torch.tensor([0.6, 3])
    c = load_c_policy(out)(states)
    ref = member_policy(load_run(tmp_path / "run"), 0)(states)
    assert (c.double() - ref).abs().max() <= 1e-9 and ref.abs().max() > 0


def _rollout(ppo, env, steps: int):
    """Drive ``ppo`` as the trainer does for ``steps`` control steps (no log, no evaluation)."""
    q, v = env.q_init.clone(), env.v_init.clone()
    td = TensorDict({}, batch_size=[len(q)])
    with torch.no_grad():
        for _ in range(steps):
            td.set("observation", env.robot.observation(q, v))
            ppo.act(td)
            q2, v2, reward, failed = env.transition(q, v, td["action"])
            td.set(("next", "observation"), env.robot.observation(q2, v2))
            td.set(("next", "reward"), reward)
            td.set(("next", "terminated"), failed)
            ppo.update(td)
            q, v = env.reinit(q2, v2, failed)


def test_gae_reads_the_values_the_critic_gives_on_the_stored_rollout():
    env, ppo = build(train_config(*PPO, "num_seeds=2", "learner.rollout_steps=1000"))
    _rollout(ppo, env, 40)  # 40 of 1000 steps: the rollout is in the buffer, not yet learnt
    stored = ppo.buffer[:, :, :40].clone()
    again = stored.clone()
    ppo.buffer = again  # recomputed in place by the critic, as a resumed old checkpoint does
    ppo._store_values()
    for key in ("state_value", ("next", "state_value")):
        assert torch.allclose(stored[key], again[key], rtol=1e-12, atol=1e-15)
    # TorchRL's GAE with the critic as its value network gives the same advantages
    from torchrl.objectives.value import GAE as TorchRLGAE

    own, critic_pass = stored.clone(), stored.exclude("state_value", ("next", "state_value"))
    ppo.gae(own)
    TorchRLGAE(gamma=ppo.cfg.gamma, lmbda=ppo.cfg.lmbda, value_network=ppo.critic,
               average_gae=False, time_dim=2)(critic_pass)  # fmt: skip
    assert torch.allclose(own["advantage"], critic_pass["advantage"], rtol=1e-10, atol=1e-12)


def test_the_loss_curves_are_the_last_epochs_minibatch_losses():
    # with lr = 0 every minibatch of the last epoch sees the same weights, and the epoch's
    # minibatches partition the rollout: their mean is the loss on the whole rollout
    env, ppo = build(train_config(*PPO, "num_seeds=2"))
    for group in ppo.optimizer.param_groups:
        group["lr"] = 0.0
    _rollout(ppo, env, 16)  # one rollout: GAE, the epochs, the curves
    rollout = ppo._learning_batch()  # still holding it (the next one overwrites it)
    curves = ppo.learning_curves()
    with torch.no_grad():
        whole = ppo.loss(rollout.view(2, -1).select(*LOSS_KEYS))
    for name in ("loss_objective", "loss_critic"):
        assert torch.allclose(curves[name][0], whole[name].mean(1), rtol=1e-9, atol=1e-12)


def test_adam_over_all_tensors_at_once_takes_the_single_tensor_steps():
    env, ppo = build(train_config(*PPO, "num_seeds=2"))
    _, other = build(train_config(*PPO, "num_seeds=2"))  # the same seeds: the same weights
    assert ppo.optimizer.defaults["foreach"] is True
    other.optimizer = torch.optim.Adam(other.params, lr=1e-3, foreach=False)
    for learner in (ppo, other):
        _rollout(learner, env, 32)  # two rollouts of 16 steps, 2 epochs each
    for a, b in zip(ppo.params, other.params):
        assert torch.equal(a, b)

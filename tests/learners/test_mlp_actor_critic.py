"""The MLP actor-critic: residual gradient, actor direction, member independence, resume."""

from __future__ import annotations

import dataclasses
import io
from copy import deepcopy

import pytest
import torch
from tensordict import TensorDict

from framework.errors import ConfigError
from framework.learner import EnvInfo
from framework.trainer import build, train
from learners.mlp import BatchedMLP
from learners.mlp_actor_critic import MLPActorCritic, MLPActorCriticConfig
from tests.conftest import train_config

F64 = torch.float64
LEG_LIMITS = [160.0, 300.0, 160.0]


def env_info(seeds=(0,), obs_dim=2, action_max=(5.0,)):
    b, nu = len(seeds), len(action_max)
    return EnvInfo(
        batch_size=b, obs_dim=obs_dim, action_dim=nu,
        action_max=torch.tensor(action_max, dtype=F64),
        reinit_observation=torch.full((b, obs_dim), 0.01, dtype=F64), dt=0.01, seeds=list(seeds),
    )  # fmt: skip


def act(learner, obs):
    return learner.act(TensorDict({"observation": obs}, batch_size=[len(obs)]))


def step(learner, obs, next_obs, reward, failed=None):
    """act on obs [B, d], then update on (obs → next_obs, reward [B]); returns the td."""
    td = act(learner, obs)
    td.set(("next", "observation"), next_obs)
    td.set(("next", "reward"), torch.as_tensor(reward, dtype=F64))
    td.set(
        ("next", "terminated"),
        torch.zeros(len(obs), dtype=torch.bool) if failed is None else failed,
    )
    return learner.update(td)


def flat(params):
    return torch.cat([p.detach().reshape(-1) for p in params])


def set_flat(params, vector):
    i = 0
    for p in params:
        p.data.copy_(vector[i : i + p.numel()].view_as(p))
        i += p.numel()


def tiny(**changes):
    """One member, a 2-3-1 critic with random (non-zero) last layer."""
    cfg = MLPActorCriticConfig(hidden=[3], zero_output=False, **changes)
    return MLPActorCritic(cfg, env_info(seeds=[4]))


X, X_NEXT = torch.tensor([[0.1, -0.4]], dtype=F64), torch.tensor([[0.15, 0.3]], dtype=F64)


def half_delta_sq(learner, theta, reward, gamma):
    params = list(learner.critic.parameters())
    keep = flat(params)
    set_flat(params, theta)
    with torch.no_grad():
        delta = reward + gamma * learner.value(X_NEXT) - learner.value(X)
    set_flat(params, keep)
    return 0.5 * delta.item() ** 2


def test_critic_step_is_the_residual_gradient_through_both_values():
    lr, reward, gamma = 0.05, 0.7, 0.8
    learner = tiny(critic_lr=lr, gamma=gamma)
    params = list(learner.critic.parameters())
    theta = flat(params)
    with torch.no_grad():
        v, v_next = learner.value(X).item(), learner.value(X_NEXT).item()
    td = step(learner, X, X_NEXT, [reward])
    assert abs(td["td_error"].item() - (reward + gamma * v_next - v)) < 1e-15
    # central finite differences of ½δ², δ = r + γV̂(x') − V̂(x), in every weight
    h, grad = 1e-6, torch.zeros_like(theta)
    for i in range(len(theta)):
        e = torch.zeros_like(theta)
        e[i] = h
        f = lambda t: half_delta_sq(learner, t, reward, gamma)  # noqa: E731
        grad[i] = (f(theta + e) - f(theta - e)) / (2 * h)
    change = flat(params) - theta
    torch.testing.assert_close(change, -lr * grad, rtol=1e-6, atol=1e-10)
    # the semi-gradient (V̂(x') held fixed) is another step: −η·δ·(−∂V̂(x)/∂w)
    delta = td["td_error"].item()
    set_flat(params, theta)
    with torch.enable_grad():
        dv = torch.autograd.grad(learner.value(X).sum(), params)
    semi = lr * delta * flat(dv)
    assert (change - semi).norm() > 0.1 * semi.norm()


@pytest.mark.parametrize("optimizer", ["sgd", "adam"])
def test_one_critic_step_reduces_the_squared_td_error(optimizer):
    learner = tiny(critic_lr=1e-3, critic_optimizer=optimizer)
    d0 = step(learner, X, X_NEXT, [0.9])["td_error"].item()
    with torch.no_grad():
        d1 = 0.9 + 0.8 * learner.value(X_NEXT).item() - learner.value(X).item()
    assert d1**2 < d0**2


def leg_learner(seeds=(0,), **changes):
    cfg = MLPActorCriticConfig(**changes)
    return MLPActorCritic(cfg, env_info(seeds, obs_dim=6, action_max=LEG_LIMITS))


def test_actor_step_by_hand_moves_a_toward_the_noise_per_joint():
    # zero last layer: only it has a gradient, ∂A_j/∂(W_L[:, j], c_j) = (h, 1), so
    # A_new − A_old = η_A δ (‖h‖² + 1) n exactly, joint by joint (eq. 10)
    lr = 0.01
    learner = leg_learner(seeds=[1, 2], actor_lr=lr)
    g = torch.Generator().manual_seed(0)
    obs = torch.randn(2, 6, generator=g, dtype=F64)
    with torch.no_grad():
        a_old = learner.preactivation(obs)
        net, h = learner.actor, obs  # h: the last hidden layer's output (obs_scale = 1)
        for w, c in zip(list(net.weights)[:-1], list(net.biases)[:-1]):
            h = torch.tanh(torch.baddbmm(c, h.unsqueeze(1), w).squeeze(1))
    td = step(learner, obs, obs, [1.0, 0.5])
    delta, n = td["td_error"], td["noise"]
    torch.testing.assert_close(delta, torch.tensor([1.0, 0.5], dtype=F64))  # V̂ = 0 at start
    with torch.no_grad():
        moved = learner.preactivation(obs) - a_old
    expected = lr * delta[:, None] * (h.square().sum(-1, keepdim=True) + 1.0) * n
    torch.testing.assert_close(moved, expected, rtol=1e-12, atol=1e-15)
    assert torch.equal(moved.sign(), n.sign())


def test_actor_step_has_a_component_along_delta_times_noise_for_any_weights():
    learner = leg_learner(seeds=[3], actor_lr=1e-4, zero_output=False)
    obs = torch.tensor([[0.1, -0.2, 0.3, 0.5, -1.0, 0.2]], dtype=F64)
    for reward, sign in ((1.0, 1.0), (-5.0, -1.0)):  # δ > 0: toward n; δ < 0: away from it
        with torch.no_grad():
            a_old = learner.preactivation(obs)
        td = step(learner, obs, obs, [reward])
        with torch.no_grad():
            moved = learner.preactivation(obs) - a_old
        assert sign * td["td_error"].item() > 0
        assert sign * (moved * td["noise"]).sum() > 0


@pytest.mark.parametrize(
    "kw",
    [
        dict(critic_optimizer="adam", noise_time_constant=0.05),
        dict(critic_lr_normalized=True, critic_lr=0.5, actor_trace=0.9, grad_clip=0.05),
    ],
)
def test_member_weights_and_actions_do_not_depend_on_the_batch(kw):
    kw = dict(hidden=[7, 5], zero_output=False, **kw)
    alone, batch = leg_learner([9], **kw), leg_learner(range(9, 29), **kw)
    for p, q in zip(alone.parameters(), batch.parameters()):
        assert torch.equal(p[0], q[0])
    assert not torch.equal(batch.actor.weights[0][0], batch.actor.weights[0][1])
    g = torch.Generator().manual_seed(1)
    obs = torch.randn(41, 20, 6, generator=g, dtype=F64)
    reward = torch.rand(40, 20, generator=g, dtype=F64)
    failed = torch.rand(40, 20, generator=g) < 0.1
    for k in range(40):
        a = step(alone, obs[k, :1], obs[k + 1, :1], reward[k, :1], failed[k, :1])
        b = step(batch, obs[k], obs[k + 1], reward[k], failed[k])
        assert torch.equal(a["action"][0], b["action"][0])
        assert torch.equal(a["td_error"][0], b["td_error"][0])
    for p, q in zip(alone.state_dict().values(), batch.state_dict().values()):
        if isinstance(p, torch.Tensor):
            assert torch.equal(p[0], q[0])


def test_batched_mlp_is_one_net_per_member():
    net = BatchedMLP([0, 1], [2, 4, 3], activation="relu", stream=7)
    x = torch.randn(2, 2, dtype=F64)
    for b in range(2):
        w0, c0, w1, c1 = net.weights[0][b], net.biases[0][b], net.weights[1][b], net.biases[1][b]
        by_hand = torch.relu(x[b] @ w0 + c0[0]) @ w1 + c1[0]
        torch.testing.assert_close(net(x)[b], by_hand, rtol=1e-14, atol=1e-15)
    assert net(x).shape == (2, 3) and net.weights[0].dtype == F64


@pytest.mark.parametrize("clip", [True, False])
def test_leg_torques_stay_within_the_per_joint_limits_when_clipped(clip):
    learner = leg_learner(seeds=range(64), sigma0=3.0, clip_action=clip)  # σ = 3 u_max
    torch.testing.assert_close(learner.u_max, torch.tensor(LEG_LIMITS, dtype=F64))
    u = act(learner, torch.zeros(64, 6, dtype=F64))["action"]
    over = (u.abs() > torch.tensor(LEG_LIMITS, dtype=F64)).any()
    if clip:
        assert not over and (u.abs() == torch.tensor(LEG_LIMITS, dtype=F64)).any()
    else:
        assert over


def test_u_max_scalar_or_list_overrides_the_effort_limit_and_bad_values_are_refused():
    assert leg_learner(u_max=50.0).u_max.tolist() == [50.0] * 3
    assert leg_learner(u_max=[1.0, 2.0, 3.0]).u_max.tolist() == [1.0, 2.0, 3.0]
    bad = [{"u_max": [1.0, 2.0]}, {"obs_scale": [1.0]}, {"critic_optimizer": "rmsprop"}]
    bad += [{"activation": "sigmoid"}, {"failure_value": "skip"}, {"grad_clip": -1.0}]
    for changes in bad:
        with pytest.raises(ConfigError):
            dataclasses.replace(MLPActorCriticConfig(), **changes).validate(6, 3)


def test_grad_clip_bounds_each_members_step():
    learner = tiny(critic_lr=1.0, grad_clip=1e-3, actor_lr=1.0)
    critic, actor = flat(learner.critic.parameters()), flat(learner.actor.parameters())
    step(learner, X, X_NEXT, [100.0])
    assert abs((flat(learner.critic.parameters()) - critic).norm().item() - 1e-3) < 1e-12
    assert (flat(learner.actor.parameters()) - actor).norm().item() <= 1e-3 + 1e-12


def test_a_non_finite_reward_leaves_the_member_unchanged():
    learner = leg_learner(seeds=[0, 1])
    before = [p.clone() for p in learner.parameters()]
    td = step(learner, torch.zeros(2, 6, dtype=F64), torch.ones(2, 6, dtype=F64), [float("nan"), 1])
    assert td["td_error"][0].isnan() and td["td_error"][1] == 1.0
    after = list(learner.parameters())
    assert all(torch.equal(p[0], q[0]) for p, q in zip(before, after))
    assert not all(torch.equal(p[1], q[1]) for p, q in zip(before, after))


OVER = ("experiment=pendulum_mlp", "sim_time=2", "num_seeds=2", "checkpoint_every=100")
OVER += ("learner.critic_optimizer=adam", "learner.critic_lr_normalized=false")
OVER += ("learner.critic_lr=0.001", "learner.noise_time_constant=0.05")
OVER += ("learner.actor_trace=0.5", "learner.failure_value=reinit")


@pytest.mark.parametrize("k", [1, 3])
def test_pendulum_run_resumes_bit_for_bit_from_a_weights_only_checkpoint(k):
    over = (*OVER, f"num_envs={k}", "starts.mode=uniform")
    checkpoints = []
    full = train(train_config(*over), on_checkpoint=lambda c: checkpoints.append(deepcopy(c)))
    assert full.log.shape[0] == 200 and torch.isfinite(full.log).all()
    buffer = io.BytesIO()
    torch.save(checkpoints[0], buffer)
    buffer.seek(0)
    ckpt = torch.load(buffer, weights_only=True)  # as framework.checkpoint reads it
    assert ckpt["learner"]["_extra_state"]["critic_optimizer"]["state"]  # adam's moments
    resumed = train(train_config(*over), resume=ckpt)
    assert full.failure_steps == resumed.failure_steps
    step = ckpt["step"]  # in memory the resumed run writes the rows from its checkpoint on
    assert torch.equal(full.log[step:], resumed.log[step:])
    for (name, p), q in zip(
        full.learner.state_dict().items(), resumed.learner.state_dict().values()
    ):
        if isinstance(p, torch.Tensor):
            assert torch.equal(p, q), name
    opt_a = full.learner.critic_optimizer.state_dict()["state"]
    opt_b = resumed.learner.critic_optimizer.state_dict()["state"]
    assert all(torch.equal(opt_a[i]["exp_avg_sq"], opt_b[i]["exp_avg_sq"]) for i in opt_a)


def test_pendulum_preset_keeps_the_papers_task():
    paper = train_config("experiment=paper_pendulum")
    mlp = train_config("experiment=pendulum_mlp")
    assert mlp.learner.name == "mlp_actor_critic"
    assert mlp.robot == paper.robot  # pendulum, reward, failure |x| ≥ 0.3, re-init
    assert (mlp.sim_time, mlp.env) == (paper.sim_time, paper.env)
    assert mlp.learner.u_max == paper.learner.u_max == 5.0


def test_policy_is_the_noise_free_action():
    learner = leg_learner(seeds=[0, 1], zero_output=False)
    obs = torch.randn(2, 6, dtype=F64)
    with torch.no_grad():
        u = learner.policy(obs)
        torch.testing.assert_close(u, learner.u_max * torch.tanh(learner.preactivation(obs)))
    assert u.shape == (2, 3)


def test_normalized_critic_step_removes_the_fraction_eta_of_delta_for_a_linear_critic():
    learner = MLPActorCritic(
        MLPActorCriticConfig(hidden=[], critic_lr=0.5, critic_lr_normalized=True), env_info()
    )
    d0 = step(learner, X, X_NEXT, [0.9])["td_error"].item()
    with torch.no_grad():
        d1 = 0.9 + 0.8 * learner.value(X_NEXT).item() - learner.value(X).item()
    assert abs(d0 - 0.9) < 1e-15 and abs(d1 - 0.45) < 1e-12


def test_actor_trace_by_autograd_and_reset_at_failure():
    lam, lr, gamma = 0.5, 0.01, 0.8
    learner = leg_learner(seeds=[2], actor_trace=lam, actor_lr=lr, zero_output=False)
    params = list(learner.actor.parameters())
    obs = torch.tensor([[0.1, -0.2, 0.3, 0.5, -1.0, 0.2]], dtype=F64)

    def grad_at(w, n):
        """Σ_j n_j ∂A_j/∂w_a at actor weights w."""
        keep = flat(params)
        set_flat(params, w)
        with torch.enable_grad():
            g = torch.autograd.grad((n * learner.preactivation(obs)).sum(), params)
        set_flat(params, keep)
        return flat(g)

    w0 = flat(params)
    td1 = step(learner, obs, obs, [1.0])
    g1 = grad_at(w0, td1["noise"].clone())
    w1 = w0 + lr * td1["td_error"].item() * g1
    torch.testing.assert_close(flat(learner.actor_traces), g1, rtol=0, atol=1e-15)
    torch.testing.assert_close(flat(params), w1, rtol=0, atol=1e-15)
    td2 = step(learner, obs, obs, [0.5])
    z2 = gamma * lam * g1 + grad_at(w1, td2["noise"].clone())  # z ← γλ z + Σ_j n_j ∂A_j/∂w_a
    torch.testing.assert_close(flat(learner.actor_traces), z2, rtol=1e-12, atol=1e-15)
    torch.testing.assert_close(flat(params), w1 + lr * td2["td_error"].item() * z2)
    step(learner, obs, obs, [0.0], failed=torch.tensor([True]))
    assert not flat(learner.actor_traces).any()


def test_the_actor_trace_is_cut_at_a_truncation():
    # a time limit or starts.every restarts the robot: its trajectory ends there as at a failure
    learner = leg_learner(seeds=[2], actor_trace=0.5, actor_lr=0.01, zero_output=False)
    obs = torch.tensor([[0.1, -0.2, 0.3, 0.5, -1.0, 0.2]], dtype=F64)
    step(learner, obs, obs, [1.0])
    assert flat(learner.actor_traces).any()
    td = act(learner, obs)
    td.set(("next", "observation"), obs)
    td.set(("next", "reward"), torch.tensor([0.5], dtype=F64))
    td.set(("next", "terminated"), torch.tensor([False]))
    td.set(("next", "truncated"), torch.tensor([True]))
    learner.update(td)
    assert not flat(learner.actor_traces).any()


def test_equilibrium_centre_and_torque_offset_come_from_the_robot():
    """With both switches, zero weights give τ_eq at any state: the leg holds its target."""
    import numpy as np

    from framework.control.linearize import equilibrium
    from framework.trainer import build

    both = ["learner.obs_center=equilibrium", "learner.action_offset=equilibrium"]
    cfg = train_config("robot=leg_swing", "learner=mlp_actor_critic", "~experiment", *both)
    env, learner = build(cfg)
    eq = equilibrium(env.robot)
    np.testing.assert_allclose(learner.action_offset.numpy(), eq.tau, atol=1e-12)
    np.testing.assert_allclose(learner.obs_center.numpy(), np.concatenate((eq.q, eq.v)))
    obs = torch.randn(1, 6, dtype=torch.float64)
    with torch.no_grad():
        np.testing.assert_allclose(learner.policy(obs)[0].numpy(), eq.tau, atol=1e-12)
    assert abs(eq.tau[0]) > 1.0  # the hip holds the leg up: not a zero offset
    with pytest.raises(ConfigError, match="learner.obs_center"):
        build(train_config("robot=leg_swing", "learner=mlp_actor_critic", "~experiment",
                           "learner.obs_center=target"))  # fmt: skip


def test_the_actor_can_have_its_own_widths_and_bad_widths_are_refused():
    opts = ("experiment=pendulum_mlp", "num_envs=1", "learner.actor_hidden=[]")
    _, learner = build(train_config(*opts))
    assert len(learner.actor.weights) == 1 and len(learner.critic.weights) == 3
    obs = torch.tensor([[0.1, -0.2]], dtype=F64)
    with torch.no_grad():
        learner.actor.weights[0].fill_(1.0)
    scaled = (obs - learner.obs_center) / learner.obs_scale
    assert torch.allclose(learner.preactivation(obs), scaled.sum(-1, keepdim=True))  # linear in x
    with pytest.raises(ConfigError) as exc:
        build(train_config("experiment=pendulum_mlp", "learner.actor_hidden=[0]"))
    assert exc.value.field == "learner.actor_hidden"


@pytest.mark.parametrize("activation", ["tanh", "relu", "elu", "silu", "softplus"])
def test_row_gradients_norms_and_sums_are_autograds_row_by_row(activation):
    """row_grads' h ⊗ g per row is the row's own autograd gradient; row_norms2 and row_sums
    are the norms of, and the weighted sums of, the groups' summed gradients."""
    from learners.mlp import row_norms2, row_sums

    net = BatchedMLP([3, 4], [2, 5, 4, 2], activation=activation, stream=1)
    g = torch.Generator().manual_seed(0)
    x = torch.randn(2, 6, 2, generator=g, dtype=F64)
    seed = torch.randn(2, 6, 2, generator=g, dtype=F64)  # ∂L/∂net(x) per row
    scale = torch.randn(2, 6, generator=g, dtype=F64)
    out, inputs, outputs = net.taped(x)
    torch.testing.assert_close(out, net(x), rtol=0, atol=0)
    grads = net.row_grads(inputs, outputs, seed)
    params = list(net.parameters())
    rows = []  # per row, every parameter's gradient of seed · net(x) for that row alone
    for b in range(2):
        for i in range(6):
            with torch.enable_grad():
                d = torch.autograd.grad((net(x)[b, i] * seed[b, i]).sum(), params)
            rows.append([t[b] for t in d])
    n = len(inputs)
    for b in range(2):
        for i in range(6):
            mine = [torch.outer(h[b, i], gr[b, i]) for h, gr in zip(inputs, grads)]
            mine += [gr[b, i][None] for gr in grads]
            for a, e in zip(mine, rows[b * 6 + i]):
                torch.testing.assert_close(a, e, rtol=1e-12, atol=1e-14)
    pairs = [[sum(rows[b * 6 + i][p] for i in (2 * j, 2 * j + 1)) for p in range(2 * n)]
             for b in range(2) for j in range(3)]  # fmt: skip
    norms = torch.stack([flat(pair).square().sum() for pair in pairs])
    torch.testing.assert_close(row_norms2(inputs, grads, 2), norms, rtol=1e-12, atol=1e-14)
    sums = row_sums(inputs, grads, scale)
    for p in range(2 * n):
        for b in range(2):
            expected = sum(scale[b, i] * rows[b * 6 + i][p] for i in range(6))
            torch.testing.assert_close(sums[p][b], expected, rtol=1e-12, atol=1e-14)
    into = [p.detach().clone() for p in params]
    row_sums(inputs, grads, scale, into=into, alpha=-0.5)
    for q, p, s in zip(into, params, sums):
        torch.testing.assert_close(q, p - 0.5 * s, rtol=1e-12, atol=1e-14)


def test_act_keeps_its_actor_pass_only_for_the_same_observation_and_weights():
    learner = leg_learner(seeds=[0, 1], zero_output=False)
    obs = torch.randn(2, 6, dtype=F64)
    tape = learner._actor_tape(obs)
    assert learner._actor_tape(obs) is tape  # act's pass, reused by the update
    assert learner._actor_tape(obs.clone()) is not tape  # another observation
    tape = learner._actor_tape(obs)
    with torch.no_grad():
        learner.actor.weights[0].add_(1.0)  # the weights moved
    assert learner._actor_tape(obs) is not tape

"""The noise-perturbed actor (eq. 10–11), σ schedule, noise table and learning-rate checks."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict

from framework.errors import ConfigError
from framework.learner import EnvInfo
from learners.actors import actor_step, noise_std, perturbed_action
from learners.noise import NoiseTable
from learners.rbf_actor_critic import RBFActorCritic, RBFActorCriticConfig


def env_info(b=1, seeds=None):
    return EnvInfo(
        batch_size=b, obs_dim=2, action_dim=1, action_max=torch.tensor([5.0]),
        reinit_observation=torch.tensor([[0.011, 0.001]] * b, dtype=torch.float64),
        dt=0.01, seeds=seeds or list(range(b)),
    )  # fmt: skip


def test_noise_std_schedule_by_hand():
    v = torch.tensor([0.0, 2.5, 4.9, 6.0, -1.0], dtype=torch.float64)
    s = noise_std(v, sigma0=0.53, v_max=5.0)
    expected = [0.53, 0.53 * 0.5, 0.53 * 0.08, 0.53 * 0.08, 0.53]
    torch.testing.assert_close(s, torch.tensor(expected, dtype=torch.float64))


def test_action_and_actor_update_by_hand():
    pre = torch.tensor([[0.3]], dtype=torch.float64)
    u = perturbed_action(
        pre,
        5.0,
        torch.tensor([0.2], dtype=torch.float64),
        torch.tensor([[1.5]], dtype=torch.float64),
    )
    assert abs(u.item() - (5 * math.tanh(0.3) + 0.2 * 1.5)) < 1e-15
    w = torch.zeros(1, 3, 1, dtype=torch.float64)
    phi = torch.tensor([[0.2, 0.5, 0.3]], dtype=torch.float64)
    actor_step(
        w,
        torch.tensor([0.4], dtype=torch.float64),
        torch.tensor([[-1.5]], dtype=torch.float64),
        phi,
        0.9,
    )
    torch.testing.assert_close(w[0, :, 0], 0.9 * 0.4 * -1.5 * phi[0], rtol=0, atol=1e-15)


def test_learner_records_noise_and_its_first_step_matches_the_equations():
    learner = RBFActorCritic(RBFActorCriticConfig(), env_info())
    obs = torch.tensor([[0.011, 0.001]], dtype=torch.float64)
    td = learner.act(TensorDict({"observation": obs}, batch_size=[1]))
    n = td["noise"]
    assert n.shape == (1, 1)
    # weights are 0: A = 0, V̂ = 0, σ = σ0 and u = σ0·n
    assert td["state_value"].item() == 0.0 and td["noise_std"].item() == 0.53
    assert abs(td["action"].item() - max(-5.0, min(5.0, 0.53 * n.item()))) < 1e-15
    td.set(("next", "observation"), torch.tensor([[0.02, 0.5]], dtype=torch.float64))
    td.set(("next", "reward"), torch.tensor([0.9], dtype=torch.float64))
    td.set(("next", "terminated"), torch.tensor([False]))
    learner.update(td)
    delta = td["td_error"]
    assert abs(delta.item() - 0.9) < 1e-15  # r + γ·0 − 0
    phi = learner.features(obs)
    phi_next = learner.features(td["next", "observation"])
    torch.testing.assert_close(learner.critic_weight, 0.6 * 0.9 * (phi - 0.8 * phi_next))
    torch.testing.assert_close(learner.actor_weight[..., 0], 0.9 * 0.9 * n.item() * phi)


def test_noise_of_a_member_does_not_depend_on_its_batch():
    alone = NoiseTable([7], 1, chunk=16)
    batch = NoiseTable([5, 6, 7], 1, chunk=16)
    a = torch.stack([alone.next() for _ in range(40)])
    b = torch.stack([batch.next() for _ in range(40)])
    assert torch.equal(a[:, 0], b[:, 2])
    assert not torch.equal(b[:, 0], b[:, 2])


def test_held_noise():
    table = NoiseTable([0], 1, hold_steps=3)
    n = torch.stack([table.next() for _ in range(9)]).flatten()
    assert n[0] == n[1] == n[2] and n[3] == n[4] == n[5] and n[2] != n[3]


@pytest.mark.parametrize("field", ["critic_lr", "actor_lr"])
@pytest.mark.parametrize("value", [0.0, -0.1, math.inf])
def test_non_positive_learning_rates_are_refused(field, value):
    cfg = RBFActorCriticConfig(**{field: value})
    with pytest.raises(ConfigError, match=rf"learner\.{field}=.*allowed: a finite number > 0"):
        cfg.validate()


@pytest.mark.parametrize("gamma", [0.0, 1.0, 1.5])
def test_gamma_outside_unit_interval_is_refused(gamma):
    with pytest.raises(ConfigError, match="learner.gamma"):
        RBFActorCriticConfig(gamma=gamma).validate()


def test_learning_rate_above_stability_bound_warns_naming_field_and_bound():
    with pytest.warns(UserWarning, match=r"learner\.critic_lr=0\.7 ≥ 2/\(1\+gamma\)\^2 = 0\.6173"):
        RBFActorCriticConfig(critic_lr=0.7).validate()
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        RBFActorCriticConfig(critic_lr=0.6).validate()  # the paper's η is inside the bound


def test_feature_cache_recomputes_only_changed_rows():
    learner = RBFActorCritic(RBFActorCriticConfig(), env_info(b=3))
    x = torch.tensor([[0.1, 0.2], [0.0, -0.5], [-0.2, 0.9]], dtype=torch.float64)
    learner._cached = (x, learner.features(x))
    moved = x.clone()
    moved[1] = torch.tensor([0.011, 0.001], dtype=torch.float64)
    torch.testing.assert_close(learner._features(moved), learner.features(moved), rtol=0, atol=0)
    assert learner._features(x) is learner._cached[1]


def test_a_checkpoint_with_the_joint_weight_buffer_still_loads():
    # checkpoints written before w and w_a became two buffers hold one "weight" [B, K, 1 + nu]
    learner = RBFActorCritic(RBFActorCriticConfig(), env_info(b=2))
    joint = torch.randn(2, learner.features.num_features, 2, dtype=torch.float64)
    old = {k: v for k, v in learner.state_dict().items() if not k.endswith("_weight")}
    learner.load_state_dict({**old, "weight": joint})
    assert torch.equal(learner.critic_weight, joint[..., 0])
    assert torch.equal(learner.actor_weight, joint[..., 1:])
    assert learner.critic_weight.is_contiguous() and learner.actor_weight.is_contiguous()


def test_the_learner_acts_after_a_run_in_inference_mode():
    # the trainer's loop runs under torch.inference_mode for this learner; φ(x') cached there
    # is not writable outside it, so an act after the run recomputes instead of writing it
    from framework.trainer import train
    from tests.conftest import train_config

    r = train(train_config("sim_time=0.5", "num_seeds=2", "learner.kernel=torch"))
    last = r.env.robot.observation(r.q, r.v)  # equal to the cached x' unless a member failed
    obs = torch.cat((last[:1], torch.tensor([[0.02, 0.1]], dtype=torch.float64)))
    td = r.learner.act(TensorDict({"observation": obs}, batch_size=[2]))
    torch.testing.assert_close(td["features"], r.learner.features(obs), rtol=0, atol=0)

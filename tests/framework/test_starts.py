"""Training distribution: start modes and pushes, their statistics, seeds and independence of B."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from framework.config import StartConfig
from framework.dynamics import inverse_mass
from framework.errors import ConfigError
from framework.pushes import PushConfig, Pushes, point_impulses
from framework.robot import make_robot
from framework.run_result import log_columns
from framework.starts import StartDistribution
from framework.trainer import build, train
from tests.conftest import train_config
from tests.framework.test_cli import assert_refused


def pendulum():
    return make_robot(train_config().robot)


def test_uniform_starts_cover_the_box_and_never_start_failed():
    robot = pendulum()
    box = ([-0.25, -1.0], [0.25, 1.0])
    d = StartDistribution(StartConfig("uniform", *box), robot, list(range(4000)))
    q, v = d.initial()
    x = torch.cat((q, v), 1)
    lo, hi = torch.tensor(box[0]).double(), torch.tensor(box[1]).double()
    assert ((x >= lo) & (x <= hi)).all()
    # U(a, b): mean (a + b)/2 = 0, std (b − a)/√12; 4000 draws: standard error ≈ std/63
    assert x.mean(0).abs().max() < 0.05 * (hi - lo).max()
    assert torch.allclose(x.std(0), (hi - lo) / math.sqrt(12), rtol=0.05)


def test_gaussian_starts_have_the_configured_spread_and_are_redrawn_when_failed():
    robot = pendulum()
    d = StartDistribution(StartConfig("gaussian", std=[0.05, 0.4]), robot, list(range(4000)))
    q, v = d.initial()
    assert torch.allclose(torch.stack((q[:, 0].std(), v[:, 0].std())),
                          torch.tensor([0.05, 0.4], dtype=torch.float64), rtol=0.06)  # fmt: skip
    wide = StartDistribution(StartConfig("gaussian", std=[0.3, 0.1]), robot, list(range(2000)))
    q, _ = wide.initial()
    assert (q.abs() < 0.3).all()  # |x| ≥ 0.3 fails: such draws are drawn again


def test_starts_repeat_by_seed_and_do_not_depend_on_the_batch():
    robot = pendulum()
    cfg = StartConfig("uniform")
    batch = StartDistribution(cfg, robot, [5, 6, 7])
    alone = StartDistribution(cfg, robot, [6])
    qb, vb = batch.initial()
    qa, va = alone.initial()
    assert torch.equal(qb[1], qa[0]) and torch.equal(vb[1], va[0])
    mask = torch.tensor([True, True, False])
    qb2, _ = batch.reinit(qb, vb, mask)
    qa2, _ = alone.reinit(qa, va, torch.tensor([True]))
    assert torch.equal(qb2[1], qa2[0]) and torch.equal(qb2[2], qb[2])  # member 2 kept its state
    again = StartDistribution(cfg, robot, [5, 6, 7])
    assert torch.equal(again.initial()[0], qb)


def test_a_trained_member_with_random_starts_and_pushes_equals_its_seed_run_alone():
    opts = ("sim_time=3", "starts.mode=uniform", "pushes.rate=2", "pushes.size=[0.5]")
    batch = train(train_config(*opts, "seed=3", "num_seeds=3", "log.members=3"))
    alone = train(train_config(*opts, "seed=4"))
    assert torch.equal(batch.log[:, 1], alone.log[:, 0])
    assert batch.failure_steps[1] == alone.failure_steps[0]


def test_pushes_arrive_at_the_configured_rate_and_change_the_velocity_by_minv_p():
    robot = pendulum()
    rate, dt, steps = 2.0, 0.01, 5000
    pushes = Pushes(PushConfig(rate, [0.5]), robot.model, list(range(40)), dt)
    p = torch.stack([pushes.next() for _ in range(steps)])  # [steps, B, 1]
    count = (p != 0).sum().item()
    expected = 40 * steps * (1 - math.exp(-rate * dt))  # ≈ 4,000
    assert abs(count - expected) < 4 * math.sqrt(expected)
    assert p.abs().max() <= 0.5 and p[p != 0].abs().mean() == pytest.approx(0.25, rel=0.05)
    q = torch.tensor([[0.1], [0.2]], dtype=torch.float64)
    v = torch.tensor([[0.3], [-0.1]], dtype=torch.float64)
    kick = torch.tensor([[0.4], [0.0]], dtype=torch.float64)
    # the pendulum's M = m l² = 1 kg·m²: Δv = p
    assert torch.allclose(pushes.apply(q, v, kick), torch.tensor([[0.7], [-0.1]]).double())


def test_pushes_are_logged_in_metrics():
    r = train(train_config("sim_time=5", "pushes.rate=4", "pushes.size=[0.3]", "log.members=1"))
    cols = log_columns(r.env)
    assert cols[-3:] == ["push_pendulum_joint", "failure", "diverged"]
    push = r.log[:, 0, cols.index(cols[-3])]
    assert 0 < (push != 0).sum() < 100 and push.abs().max() <= 0.3
    plain = train(train_config("sim_time=1"))
    assert not any(c.startswith("push") for c in log_columns(plain.env))


def test_pushes_on_a_floating_foot_log_one_column_per_dof():
    """leg_stand: nv = 6 (the foot's x, z, pitch and three joints) but nu = 3; the impulse p
    [nv] is logged per velocity dof (this crashed the step log when named per actuator)."""
    r = train(train_config("robot=leg_stand", "learner=lqr", "sim_time=0.5", "pushes.rate=20",
                           "pushes.size=[1]", "log.members=1", "num_seeds=2"))  # fmt: skip
    cols = log_columns(r.env)
    pushed = [c for c in cols if c.startswith("push_")]
    assert len(pushed) == r.env.robot.model.nv == 6
    p = r.log[:, 0, cols.index(pushed[0]) : cols.index(pushed[-1]) + 1]
    assert (p != 0).any() and p.abs().max() <= 1.0


def test_pushes_until_stops_them_and_keeps_the_run_before_it_bit_for_bit():
    """pushes.until = 0.5: the first half is the always-pushed run's, step for step; the second
    half has no push (the success rule's half runs unpushed)."""
    args = ("sim_time=4", "pushes.rate=4", "pushes.size=[0.3]", "log.members=1")
    always, half = train(train_config(*args)), train(train_config(*args, "pushes.until=0.5"))
    col, steps = log_columns(half.env).index("push_pendulum_joint"), half.log.shape[0]
    assert (always.log[steps // 2 :, 0, col] != 0).any()
    assert (half.log[steps // 2 :, 0, col] == 0).all()
    assert torch.equal(half.log[: steps // 2], always.log[: steps // 2])


def test_a_push_at_a_point_acts_through_the_physics_as_its_impulse():
    """pushes.at = the pendulum's CoM: over the period it is drawn in, the push p (N·s) changes
    the velocity by M⁻¹Jᵀp (to the period's other forces), against the same run unpushed."""
    args = ("learner=lqr", "sim_time=3", "log.members=1")
    plain = train(train_config(*args))
    pushed = train(train_config(*args, "pushes.rate=1", "pushes.size=[0.2]",
                                "pushes.at=pendulum_joint:com"))  # fmt: skip
    cols = log_columns(pushed.env)
    assert cols[-3:] == ["push_x", "failure", "diverged"]
    p = pushed.log[:, 0, cols.index("push_x")]
    k = int(p.nonzero()[0])
    assert torch.equal(pushed.log[: k + 1, :, :2], plain.log[: k + 1, :, :2])
    model = pushed.env.robot.model
    q = pushed.log[k, 0, :1].numpy()
    jac, axes = point_impulses(model, np.zeros(1), "pendulum_joint:com")
    dv = inverse_mass(model, model.createData(), q) @ (jac.T @ [float(p[k])])
    got = pushed.log[k + 1, 0, 1] - plain.log[k + 1, 0, 1]
    assert axes == ["x"] and abs(dv[0]) > 0.05
    assert float(got) == pytest.approx(dv[0], rel=0.03)


def test_bad_start_and_push_fields_are_refused():
    for overrides, field in [
        (["starts.mode=box"], "starts.mode"),
        (["starts.mode=uniform", "starts.low=[0.1]"], "starts.low"),
        (["pushes.rate=-1"], "pushes.rate"),
        (["pushes.size=[-0.5]"], "pushes.size"),
        (["pushes.until=1.5"], "pushes.until"),
        (["pushes.rate=1", "pushes.size=[1]", "pushes.at=elbow"], "pushes.at"),
        (["pushes.rate=1", "pushes.size=[1,2]", "pushes.at=pendulum_joint"], "pushes.size"),
    ]:
        with pytest.raises(ConfigError) as exc:
            build(train_config(*overrides))
        assert exc.value.field == field


@pytest.mark.parametrize(
    "args,expected",
    [
        (["starts.mode=box"], "starts.mode='box' is invalid; allowed: fixed, uniform, gaussian"),
        (["starts.mode=uniform", "starts.low=[0.1,0.2,0.3]"],
         "starts.low=[0.1, 0.2, 0.3] is invalid; allowed: 2 finite numbers (δq then δv of "
         "pendulum), or null"),
        (["pushes.rate=-2"], "pushes.rate=-2.0 is invalid; allowed: a finite number of pushes"),
        (["pushes.size=[-1]"], "pushes.size=[-1.0] is invalid; allowed: finite numbers ≥ 0"),
        (["pushes.rate=1", "pushes.at=elbow"],
         "pushes.at='elbow' is invalid; allowed: a joint, or JOINT:com, of pendulum_joint"),
        (["eval.seconds=0"], "eval.seconds=0.0 is invalid; allowed: a finite number of seconds"),
        (["eval.low=[0.1]"], "eval.low=[0.1] is invalid; allowed: 2 finite numbers"),
        (["eval.low=[0.4,0]", "eval.high=[0.5,0]"],
         "allowed: a start set with at least one start that does not already fail"),
        (["eval.samples=0", "eval.starts=sample"], "eval.samples=0 is invalid"),
        (["eval.starts_per_member=0"],
         "eval.starts_per_member=0 is invalid; allowed: null (auto) or an integer ≥ 1"),
    ],
)  # fmt: skip
def test_bad_training_distribution_and_eval_exit_2_with_one_line(
    tmp_path, args, expected, reliability
):
    assert_refused(tmp_path, args, expected, reliability)


def test_a_push_table_is_allocated_only_where_pushes_are_on():
    # item 5 of issue 29: every env held a [rows, 1024, nv] table (0.95 GiB for a 1024-seed
    # pendulum evaluation) even with pushes off
    robot = pendulum()
    off = Pushes(PushConfig(), robot.model, list(range(1024)), 0.01)
    assert off._table.numel() == 1024 and not off.active  # one zero row per robot
    assert torch.equal(off.next(), torch.zeros(1024, 1, dtype=torch.float64))
    assert off.state_dict()["table"] is None
    on = Pushes(PushConfig(2.0, [0.5]), robot.model, list(range(4)), 0.01)
    assert on._table.shape == (4, 1024, 1) and on.state_dict()["table"].shape == (4, 1024, 1)


def test_the_input_scale_leaves_entries_the_start_box_does_not_span_unscaled():
    """leg_stand's foot starts flat at rest (zero-width box entries): its inputs are not blown
    up (scale 1, not a floor of 1e-3), the leg's are scaled by the box; on the free flyer the
    velocities take the box's scale and the configuration (a quaternion among it) none."""
    import robots  # noqa: F401  (registers leg_stand_3d)
    from framework.robot import ROBOTS
    from framework.starts import observation_scale

    stand = make_robot(ROBOTS.get("leg_stand").config_class())
    _, scale = observation_scale(stand)
    assert scale.tolist() == [1.0] * 3 + [0.03] * 3 + [1.0] * 3 + [0.2] * 3
    stand3 = make_robot(ROBOTS.get("leg_stand_3d").config_class())
    centre, scale = observation_scale(stand3)
    assert len(scale) == 25 and scale[:13].tolist() == [1.0] * 13
    assert scale[13:].tolist() == [1.0] * 6 + [0.2] * 6 and centre[6] == 1.0  # qw of the foot
    pendulum = make_robot(ROBOTS.get("pendulum").config_class())
    lo, hi = pendulum.start_box()
    assert observation_scale(pendulum)[1].tolist() == [(h - lo_) / 2 for lo_, h in zip(lo, hi)]


def test_starts_every_restarts_each_robot_from_its_next_start_as_a_truncation():
    """starts.every = 0.05 s: every 5 periods robot 0 is at its member's next drawn start (the
    first failure-free 0.3 s of a PPO run near upright), and the learner saw truncations."""
    cfg = train_config("experiment=pendulum_ppo", "num_envs=1", "starts.mode=uniform",
                       "starts.every=0.05", "sim_time=0.3", "learner.rollout_steps=8",
                       "learner.minibatch_size=8", "starts.low=[-0.05,-0.1]",
                       "starts.high=[0.05,0.1]")  # fmt: skip
    r = train(cfg)
    assert r.failures.sum() == 0
    draws = StartDistribution(cfg.starts, make_robot(cfg.robot), [cfg.seed])
    draws.initial()  # the env's constructor draws its own initial states first
    x = r.log[:, 0, :2]
    q, v = draws.initial()
    for k in range(0, 30, 5):
        if k:
            q, v = draws.reinit(q, v, torch.tensor([True]))
        assert torch.equal(x[k], torch.cat((q[0], v[0]))), k
    assert not torch.equal(x[4], x[5]) and (x[6] - x[5]).abs().max() < 0.05  # a jump, then flow
    with pytest.raises(ConfigError, match="starts.every"):
        StartConfig(every=0).validate()


def test_starts_every_until_stops_the_restarts_for_the_rest_of_the_run():
    opts = ("experiment=pendulum_ppo", "num_envs=1", "starts.mode=uniform", "starts.every=0.05",
            "sim_time=0.3", "learner.rollout_steps=8", "learner.minibatch_size=8",
            "starts.low=[-0.05,-0.1]", "starts.high=[0.05,0.1]")  # fmt: skip
    full, half = train(train_config(*opts)), train(train_config(*opts, "starts.every_until=0.5"))
    assert torch.equal(full.log[:15], half.log[:15])  # restarts at 5 and 10, as before
    steps = (half.log[16:, 0, :2] - half.log[15:-1, 0, :2]).abs().max(-1).values
    jumps = (full.log[16:, 0, :2] - full.log[15:-1, 0, :2]).abs().max(-1).values
    assert steps.max() < 0.05 and jumps.max() > steps.max()  # none after step 15: it flows on

"""The evaluation at large B: each member from its own sample of starts, in bounded chunks."""

from __future__ import annotations

import math

import torch

from framework import evaluation_starts as start_sets
from framework.config import EvalConfig
from framework.control.basin import per_member
from framework.control.closed_loops import closed_loops, member_picks, settle_tolerance
from framework.control.evaluation import evaluate
from framework.control.lqr import lqr_controller
from framework.evaluation_starts import MIN_STARTS, starts_per_member
from tests.framework.test_evaluation import HoldWithin, pendulum_env


def test_a_sampled_member_holds_exactly_what_the_full_evaluation_holds_on_its_starts():
    env, info = pendulum_env(3)
    learner = HoldWithin(info, [0.12, 0.07, 0.2])
    full = evaluate(env, learner, EvalConfig())  # the 11 × 11 grid
    sampled = evaluate(env, learner, EvalConfig(starts_per_member=20))
    tested = sampled.tested
    assert tested.sum(1).tolist() == [20, 20, 20]
    assert not torch.equal(tested[0], tested[1])  # each member its own sample
    assert torch.equal(sampled.held, full.held & tested)
    own = (full.held & tested).sum(1).double() / 20
    assert sampled.basin.tolist() == own.tolist()
    ref = full.held_lqr & tested
    assert (
        sampled.basin_vs_lqr.tolist() == ((full.held & ref).sum(1).double() / ref.sum(1)).tolist()
    )
    assert sampled.basin_lqr == full.basin_lqr  # the LQR runs from every start
    s = sampled.summary()
    assert s["eval_starts_per_member"] == 20 and s["eval_starts"] == 121
    assert full.summary()["eval_starts_per_member"] == 121
    torque = sampled.members.torque
    assert torch.isnan(torque[~tested]).all() and torch.isfinite(torque[tested]).all()


def test_only_a_large_evaluation_over_the_loops_cost_is_sampled():
    cfg = EvalConfig()
    # 2048 members × 121 starts × 500 steps, after a loop of 12,000 steps each: 24 starts fit
    assert starts_per_member(cfg, 2048, 121, 500, 12_000) == 24
    assert starts_per_member(cfg, 100, 121, 500, 12_000) == 121  # 6 M robot-steps: all
    assert starts_per_member(cfg, 2048, 121, 500, 0) == 121  # loop unknown: all
    assert starts_per_member(cfg, 2048, 256, 500, 16 * 48_000) == 256  # within the loop's
    assert starts_per_member(cfg, 4096, 121, 500, 2_000) == MIN_STARTS
    assert starts_per_member(EvalConfig(starts_per_member=7), 2, 121, 500, 0) == 7
    assert starts_per_member(EvalConfig(starts_per_member=500), 2, 121, 500, 0) == 121


def test_a_members_sample_is_its_own_alone_as_in_a_batch():
    env, _ = pendulum_env(1)
    starts = start_sets.test_starts(EvalConfig(kicks=[1.0]), env.robot)
    batch = member_picks(starts, [5, 6, 7], 30)
    alone = member_picks(starts, [7], 30)
    assert torch.equal(batch[2], alone[0]) and not torch.equal(batch[0], batch[1])
    box = batch[:, :30]
    assert (box.diff(dim=1) > 0).all() and starts.in_box[box].all()  # sorted, distinct, box
    kicks = torch.nonzero(~starts.in_box).reshape(-1)
    assert all(torch.equal(row[30:], kicks) for row in batch)  # every kick start, always


def test_closed_loops_in_small_chunks_equal_one_batch():
    env, info = pendulum_env(2)
    learner = HoldWithin(info, [0.12, 0.07])
    starts = start_sets.test_starts(EvalConfig(), env.robot)
    tol = settle_tolerance(starts, 0.1)

    def members(obs: torch.Tensor) -> torch.Tensor:
        return learner.policy(obs.reshape(2, len(obs) // 2, -1)).reshape(len(obs), -1)

    jobs = [(members, 2), (lqr_controller(env.robot, env.dt), 1)]
    picks = [member_picks(starts, [0, 1], 40), torch.arange(len(starts.q))[None]]
    one = closed_loops(env, jobs, starts, 3.0, tol, picks)
    small = closed_loops(env, jobs, starts, 3.0, tol, picks, chunk_robots=7)
    assert [o.held.shape for o in one] == [(2, 40), (1, 121)]
    for a, b in zip(one, small):
        assert torch.equal(a.held, b.held) and torch.equal(a.settled, b.settled)
        # the LQR's gain product rounds by batch size (BLAS), ~1e-16 of a torque
        torch.testing.assert_close(a.torque, b.torque, rtol=1e-12, atol=0)
    assert one[0].held.any() and not one[0].held.all()


def test_a_member_tested_from_none_of_the_starts_a_fraction_counts_is_listed_as_none():
    s = per_member(torch.tensor([0.5, math.nan, 0.25], dtype=torch.float64), "basin_vs_lqr")
    assert s["basin_vs_lqr"] == [0.5, None, 0.25] and s["basin_vs_lqr_median"] == 0.375
    assert per_member(torch.tensor([math.nan]), "x") == {
        "x": [None],
        "x_median": None,
        "x_q10": None,
        "x_q90": None,
    }

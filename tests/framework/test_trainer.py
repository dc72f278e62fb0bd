"""The online loop: reproducibility, batching, and that the paper's learner learns something."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from framework.run_result import STAT_QUANTILES, STAT_SIGNALS, log_columns
from framework.stages import STAGES, StageTimer
from framework.trainer import build, train
from tests.conftest import replace, train_config


def test_seeded_run_repeats_bit_for_bit():
    cfg = train_config("sim_time=3", "seed=11")
    a, b = train(cfg), train(cfg)
    assert torch.equal(a.log, b.log)
    assert a.failure_steps == b.failure_steps
    assert torch.equal(a.learner.critic_weight, b.learner.critic_weight)


def test_batch_member_equals_a_run_of_its_seed_alone():
    batch = train(train_config("sim_time=4", "seed=3", "num_seeds=4", "log.members=4"))
    for i in range(4):
        alone = train(train_config("sim_time=4", f"seed={3 + i}"))
        assert alone.failure_steps[0] == batch.failure_steps[i]
        assert torch.equal(alone.log[:, 0], batch.log[:, i])
        assert torch.equal(alone.learner.critic_weight[0], batch.learner.critic_weight[i])
        assert torch.equal(alone.learner.actor_weight[0], batch.learner.actor_weight[i])


def test_failures_are_reinitialised_and_counted():
    r = train(train_config("sim_time=5", "seed=0"))
    failed_rows = r.log[:, 0, log_columns(r.env).index("failure")].nonzero().flatten().tolist()
    assert failed_rows == r.failure_steps[0] and r.failures[0] == len(failed_rows) > 0
    x = r.log[:, 0, 0]
    for k in failed_rows[:-1]:
        assert x[k + 1].item() == 0.011  # the state after a failure is the re-initial one
    assert (x.abs() < 0.3).all()  # no logged state is a failed one


def test_value_estimate_grows_from_zero_toward_v_max():
    r = train(train_config("sim_time=30", "seed=0"))
    value = r.log[:, 0, 3]
    assert value[0] == 0.0
    assert value[-500:].mean() > 1.0  # learnt: far above the initial 0, below V_max = 5
    assert value.max() < 5.0 * 1.5


EXPERIMENT_DIR = Path(__file__).parents[2] / "conf" / "experiment"
EXPERIMENTS = sorted(p.stem for p in EXPERIMENT_DIR.glob("*.yaml"))


def steps_to_learn(learner) -> int:
    """Control steps a run needs for its learner to update its weights: PPO learns at the end
    of a rollout, only in the part of the run it explores (explore_until); SAC after its warm-up;
    the others each step."""
    if learner.name == "sac":
        return math.ceil(learner.warmup_steps / learner.explore_until)
    if learner.name != "ppo":
        return 1
    return math.ceil(learner.rollout_steps / learner.explore_until)


def preset_values(experiment: str) -> dict:
    """Dotted key → value of what a preset's file sets (the presets it extends first), its
    group choices as ``<group>.name``."""
    node = OmegaConf.to_container(OmegaConf.load(EXPERIMENT_DIR / f"{experiment}.yaml"))
    values = {}
    for entry in node.pop("defaults", []):
        if isinstance(entry, str):  # another preset of experiment/
            values.update(preset_values(entry))
        else:  # override /group: choice
            ((group, choice),) = entry.items()
            values[f"{group.removeprefix('override /')}.name"] = choice

    def walk(tree: dict, prefix: str) -> None:
        for key, value in tree.items():
            if isinstance(value, dict):
                walk(value, f"{prefix}{key}.")
            else:
                values[f"{prefix}{key}"] = value

    walk(node, "")
    return values


def weights(learner) -> dict[str, torch.Tensor]:
    """The tensors of a learner's state (weights, traces, normalisers)."""
    return {k: v for k, v in learner.state_dict().items() if torch.is_tensor(v)}


@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_every_experiment_preset_composes_and_trains(experiment):
    """The preset's values reach the config; B = 2 members run its loop with a finite,
    well-formed record, no divergence, torques within bounds, no failed state kept, failures
    logged where they are counted, and a learner whose weights moved (one with weights)."""
    cfg = train_config(f"experiment={experiment}", "num_seeds=2")
    composed = OmegaConf.structured(cfg)
    for key, value in preset_values(experiment).items():
        assert OmegaConf.select(composed, key) == value, key
    steps = max(20, steps_to_learn(cfg.learner) + 1)
    cfg = replace(cfg, sim_time=steps * cfg.env.dt)
    torch.manual_seed(cfg.seed)  # as train() does before it builds
    _, untrained = build(cfg)
    r = train(cfg)
    env, robot, b, k = r.env, r.env.robot, cfg.num_seeds, cfg.num_envs
    columns = log_columns(env)
    assert r.cfg.steps == steps and r.log.shape == (steps, b, len(columns))
    assert torch.isfinite(r.log).all()  # x, u, V̂, δ, σ, sensors, pushes, flags
    assert (r.diverged == 0).all() and (r.log[:, :, columns.index("diverged")] == 0).all()
    u = r.log[:, :, [columns.index(a) for a in robot.action_names()]]
    assert (u.abs() <= env.tau_max + 1e-12).all()
    nq = r.q.shape[1]  # the observation is (q, v): no logged or final state is a failed one
    x = r.log[:, :, : env.state_dim].reshape(-1, env.state_dim)
    assert not robot.failure(x[:, :nq], x[:, nq:]).any()
    assert r.q.shape == (b * k, nq) and not robot.failure(r.q, r.v).any()
    failed = r.log[:, :, columns.index("failure")]
    assert ((failed == 0) | (failed == 1)).all()
    for i in range(b):  # the log holds robot 0 of each member (with K = 1, all its robots)
        robot0 = failed[:, i].nonzero().flatten().tolist()
        if k == 1:
            assert r.failure_steps[i] == robot0 and r.failures[i] == len(robot0)
        else:
            assert set(robot0) <= set(r.failure_steps[i]) and r.failures[i] >= len(robot0)
    every = cfg.log.stats_every
    assert r.stats.shape == (steps // every, len(STAT_SIGNALS), len(STAT_QUANTILES))
    assert torch.isfinite(r.stats).all() and (r.stats[:, :, 0] <= r.stats[:, :, 2]).all()
    assert r.final_value.shape == (b,) and torch.isfinite(r.final_value).all()
    before, after = weights(untrained), weights(r.learner)
    assert before.keys() == after.keys()
    if before:  # a learner with no state (the LQR) learns nothing
        assert any(not torch.equal(before[n], after[n]) for n in before), "learnt nothing"


def test_short_training_run_every_robot(robot_name):
    """Every registered robot (third-party ones included) trains under the MLP learner."""
    cfg = train_config(f"robot={robot_name}", "learner=mlp_actor_critic", "~experiment",
                       "sim_time=0.3", "num_seeds=2", "log.members=2")  # fmt: skip
    r = train(cfg)
    assert r.log.shape[:2] == (30, 2)
    assert torch.isfinite(r.log).all()  # states, torques, V̂, δ, σ, sensors: no NaN, no inf
    assert (r.diverged == 0).all()
    u = r.log[:, :, r.env.obs_dim : r.env.obs_dim + r.env.nu]
    assert (u.abs() <= r.env.tau_max + 1e-12).all()


def test_the_stage_timer_accounts_for_the_loops_wall_time():
    timer = StageTimer()
    r = train(train_config("sim_time=2", "num_seeds=3"), timer=timer)
    assert set(timer.seconds) == set(STAGES) and min(timer.seconds.values()) > 0
    spent = sum(timer.seconds.values())
    assert 0.9 * r.wall_time <= spent <= r.wall_time


def test_the_quantiles_over_members_are_torch_quantiles_bit_for_bit():
    # the trainer takes order statistics from np.partition instead of torch's full sort;
    # ties, NaN and inf rows included, the values must be torch.quantile's (both sorts may
    # place a tied −0.0 and +0.0 either way, so the sign of a zero quantile may differ)
    from framework.run_result import STAT_QUANTILES, row_quantiles

    q = torch.tensor(STAT_QUANTILES, dtype=torch.float64)
    g = torch.Generator().manual_seed(0)
    for n in (2, 3, 64, 1024, 4097):
        for trial in range(20):
            x = torch.randn(5, n, generator=g, dtype=torch.float64)
            x[1] = x[1].round()
            x[2, ::3] = -0.0 if trial % 2 else 0.0
            if trial % 3 == 0:
                x[3, n // 2] = float("nan")
            if trial % 4 == 0:
                x[4, 0] = float("inf")
            expected = torch.quantile(x, q, dim=1).T
            got = row_quantiles(x, q)
            assert torch.equal(got.isnan(), expected.isnan()), (n, trial)
            assert torch.equal(got.nan_to_num(7.0), expected.nan_to_num(7.0)), (n, trial)
            nonzero = expected != 0
            assert torch.equal(got.signbit()[nonzero], expected.signbit()[nonzero])

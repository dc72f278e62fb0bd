"""kernel: torch's C replica (learners/rbf_exact.py): torch's operations' bits, or not used."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch

from framework.learner import EnvInfo
from framework.trainer import build, train
from learners import rbf_exact, rbf_fused_kernels
from learners.features import RBFConfig, RBFFeatures
from learners.rbf_actor_critic import RBFActorCritic, RBFActorCriticConfig
from tests.conftest import train_config

REPLICA, OPS = "torch, in its C replica", "torch, its operations"
needs_replica = pytest.mark.skipif(
    not rbf_fused_kernels.available("exact") or rbf_exact.mkl_functions() is None,
    reason="no exact C extension built, or a torch without MKL",
)


def _train(overrides, replica: bool, monkeypatch):
    """A run of ``overrides`` with the replica allowed, or with torch's operations only."""
    with monkeypatch.context() as m:
        if not replica:
            m.setattr(rbf_exact, "replica", lambda learner, env: None)
        result = train(train_config(*overrides))
    assert result.learner.runs_in == (REPLICA if replica else OPS)
    return result


@needs_replica
@pytest.mark.parametrize(
    "overrides",
    [("sim_time=60",), ("sim_time=20", "num_seeds=70", "starts.mode=uniform"),
     ("sim_time=30", "num_seeds=3", "learner.failure_value=reinit",
      "learner.failure_penalty=0.3"),
     ("sim_time=30", "learner.failure_value=next", "learner.clip_action=false",
      "pushes.rate=1.0", "pushes.size=[0.3]", "log.td_gram_every=5"),
     ("sim_time=20", "learner.action_offset=lqr", "starts.mode=uniform"),
     ("sim_time=10", "robot=cartpole", "learner.rbf.num_centres=[3,3,4,5]",
      "learner.rbf.low=[-1,-0.3,-1,-1]", "learner.rbf.high=[1,0.3,1,1]"),
     ("experiment=pendulum_balance", "sim_time=20", "num_seeds=3"),
     ("experiment=pendulum_robust", "sim_time=20", "num_seeds=70"),
     ("sim_time=20", "num_seeds=2", "starts.mode=uniform", "learner.critic_trace=0.5",
      "learner.actor_tanh_gradient=true", "learner.actor_trace=0.7",
      "learner.failure_value=reinit"),
     ("sim_time=10", "robot=leg_swing", "learner.rbf.num_centres=[2,2,3,2,2,2]",
      "learner.rbf.low=[-1,-1,-1,-2,-2,-2]", "learner.rbf.high=[1,1,1,2,2,2]",
      "learner.actor_tanh_gradient=true", "learner.critic_lr_normalized=true",
      "learner.critic_lr=0.5")],
    ids=["paper", "70-seeds-torch-features", "reinit-penalty", "next-pushes-gram", "residual",
         "cartpole-padded", "balance-preset", "robust-preset-70-seeds", "traces-tanh-gradient",
         "leg-3-actuators"],
)  # fmt: skip
def test_the_replica_runs_the_torch_kernel_bit_for_bit(overrides, monkeypatch):
    ops, c = (_train(overrides, replica, monkeypatch) for replica in (False, True))
    assert torch.equal(ops.log.view(torch.int64), c.log.view(torch.int64))  # NaN's bits too
    assert torch.equal(ops.failures, c.failures)
    for name in ("critic_weight", "actor_weight"):
        a, b = getattr(ops.learner, name), getattr(c.learner, name)
        assert torch.equal(a.view(torch.int64), b.view(torch.int64))
    assert ops.learner.critic_weight.abs().sum() > 0  # it learnt something


@needs_replica
def test_a_replica_whose_bits_differ_is_not_used(monkeypatch):
    # the probe must catch a replica that rounds otherwise: here its sums may add 8 or 2
    # lanes only, where torch's add 4; or its tanh is MKL's exp
    assert build(train_config())[1].runs_in == REPLICA
    with monkeypatch.context() as m:
        m.setattr(rbf_exact, "LANES", (8, 2))
        assert build(train_config())[1].runs_in == OPS
    vexp, _ = rbf_exact.mkl_functions()
    monkeypatch.setattr(rbf_exact, "mkl_functions", lambda: (vexp, vexp))
    assert build(train_config())[1].runs_in == OPS


@pytest.mark.parametrize(
    "overrides",
    [("num_envs=2",), ("learner.rbf.num_centres=[20,20]",),
     ("learner.kernel=numpy",), ("learner.kernel=fused",)],
    ids=["robots-per-member", "large-bmm", "numpy-kernel", "fused-kernel"],
)  # fmt: skip
def test_what_the_replica_does_not_cover_runs_torch_operations(overrides):
    kernel = next((o.split("=")[1] for o in overrides if o.startswith("learner.kernel")), None)
    assert build(train_config(*overrides))[1].runs_in == (kernel or OPS)


@needs_replica
@pytest.mark.parametrize(
    "cfg",
    [RBFConfig(), RBFConfig(num_centres=[5, 7, 3], low=[-1, -2, 0], high=[1, 2, 3]),
     RBFConfig(num_centres=[4, 9], low=[-1, -1], high=[1, 1], size=[0.7, 5.0]),
     RBFConfig(num_centres=[3, 40], low=[-1, -1], high=[1, 1])],
    ids=["paper", "3-d padded", "sizes", "long-sum"],
)  # fmt: skip
def test_the_replica_features_are_the_torch_features_bit_for_bit(cfg):
    # on and far off the grid (where the softmax's far tail underflows), NaN and inf in
    d = len(cfg.num_centres)
    zero = torch.zeros(1, d, dtype=torch.float64)
    info = EnvInfo(1, d, 1, torch.ones(1), reinit_observation=zero, dt=0.01, seeds=[0])
    learner = RBFActorCritic(RBFActorCriticConfig(rbf=cfg), info)
    kernel = learner._fused  # the replica, proven on the learner's probe
    feats = RBFFeatures(cfg)
    lo, hi = feats.axis_centres.amin(-1).numpy(), feats.axis_centres.amax(-1).numpy()
    x = lo + (hi - lo) * (6 * np.random.default_rng(0).random((3000, len(lo))) - 2.5)
    x[7], x[8, 0] = np.nan, np.inf
    ref = feats.torch_forward(torch.from_numpy(x)).numpy()
    out = np.empty_like(ref)
    kernel.lib.rbf_features(kernel._ref, x.ctypes.data, len(x), out.ctypes.data)
    assert np.isnan(out[7]).all() and np.isnan(out[8]).all()
    np.testing.assert_array_equal(out.view(np.int64)[9:], ref.view(np.int64)[9:])


def test_the_exact_extension_is_built_where_a_compiler_is():
    # pip builds it where a C compiler is: a skipped replica suite must not hide a failed build
    if shutil.which("cc") or shutil.which("gcc"):
        assert rbf_fused_kernels.available("exact")

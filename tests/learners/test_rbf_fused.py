"""learner.kernel=fused: the paper's step as one compiled pass, against the torch kernel."""

from __future__ import annotations

import ctypes
import shutil

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from framework.errors import ConfigError
from framework.learner import EnvInfo
from framework.trainer import build, train
from learners import rbf_fused
from learners.features import RBFConfig, RBFFeatures
from learners.rbf_actor_critic import RBFActorCritic, RBFActorCriticConfig
from tests.conftest import train_config
from tests.learners.kernel_checks import assert_learns_like_torch, assert_resumes_bit_for_bit

needs_extension = pytest.mark.skipif(not rbf_fused.available(), reason="no C extension built")


@needs_extension
@pytest.mark.parametrize(
    "overrides",
    [(), ("learner.failure_value=reinit", "learner.failure_penalty=0.5"),
     ("learner.failure_value=next", "learner.clip_action=false"), ("learner.action_offset=lqr",),
     ("starts.mode=uniform", "pushes.rate=1.0", "pushes.size=[0.3]", "log.td_gram_every=5"),
     ("learner.critic_lr_normalized=true", "learner.critic_lr=0.5", "learner.critic_trace=0.5",
      "learner.actor_trace=0.9", "learner.failure_value=reinit"),
     ("learner.actor_tanh_gradient=true", "learner.actor_trace=0.5", "starts.mode=uniform"),
     ("robot=cartpole", "learner.rbf.num_centres=[3,3,4,4]", "learner.rbf.low=[-1,-0.3,-1,-1]",
      "learner.rbf.high=[1,0.3,1,1]", "learner.critic_trace=0.3"),
     ("robot=leg_swing", "learner.rbf.num_centres=[3,3,3,2,2,2]",
      "learner.rbf.low=[-1,-1,-1,-2,-2,-2]", "learner.rbf.high=[1,1,1,2,2,2]",
      "learner.actor_tanh_gradient=true", "learner.actor_trace=0.5")],
    ids=["paper", "reinit", "next", "residual", "starts-pushes-gram", "normalized-traces",
         "tanh-gradient", "cartpole-4d", "leg-3-actuators"],
)  # fmt: skip
def test_the_fused_kernel_learns_what_the_torch_kernel_learns(overrides):
    assert_learns_like_torch("fused", overrides)


@needs_extension
def test_the_fused_kernel_resumes_bit_for_bit():
    assert_resumes_bit_for_bit("fused")


@needs_extension
def test_weights_written_after_an_update_are_read_by_the_next_act():
    # the update leaves V̂(x') and A(x') for the next act; a write to w or w_a in between
    # (here: a checkpoint loaded) must void them
    result = train(train_config("sim_time=1", "learner.kernel=fused"))
    learner = result.learner
    obs = result.env.robot.observation(result.q, result.v)
    td = TensorDict({"observation": obs}, batch_size=[1])
    learner.act(td)
    nxt = TensorDict(
        {"observation": obs, "reward": torch.ones(1, dtype=torch.float64),
         "terminated": torch.zeros(1, dtype=torch.bool)}, batch_size=[1],
    )  # fmt: skip
    td.set("next", nxt)
    learner.update(td)  # the cache now holds V̂(obs) with the new weights
    learner.critic_weight.mul_(2.0)
    learner.actor_weight.mul_(-1.0)
    learner.act(td)
    torch.testing.assert_close(td["state_value"], learner.value(obs), rtol=0, atol=1e-12)


@needs_extension
@pytest.mark.parametrize(
    "cfg",
    [RBFConfig(), RBFConfig(num_centres=[5, 7, 3], low=[-1, -2, 0], high=[1, 2, 3]),
     RBFConfig(num_centres=[4, 9], low=[-1, -1], high=[1, 1], size=[0.7, 5.0])],
    ids=["paper", "3-d padded", "sizes"],
)  # fmt: skip
def test_the_fused_features_are_the_torch_features(cfg):
    # two exponentials per dimension (a geometric recurrence from the nearest centre) instead
    # of n_d: equal to rounding, on and far off the grid; NaN in gives NaN out
    d = len(cfg.num_centres)
    zero = torch.zeros(1, d, dtype=torch.float64)
    info = EnvInfo(1, d, 1, torch.ones(1), reinit_observation=zero, dt=0.01, seeds=[0])
    learner = RBFActorCritic(RBFActorCriticConfig(rbf=cfg, kernel="fused"), info)
    kernel, feats = learner._fused, RBFFeatures(cfg)
    lo, hi = feats.axis_centres.amin(-1).numpy(), feats.axis_centres.amax(-1).numpy()
    x = lo + (hi - lo) * (4 * np.random.default_rng(0).random((2000, len(lo))) - 1.5)
    x[7] = np.nan
    ref = feats(torch.from_numpy(x)).numpy()
    out = np.empty_like(ref)
    kernel.lib.rbf_features(kernel._ref, x.ctypes.data, len(x), out.ctypes.data)
    assert np.isnan(out[7]).all() and np.isnan(ref[7]).all()
    np.testing.assert_allclose(np.delete(out, 7, 0), np.delete(ref, 7, 0), rtol=0, atol=1e-14)


def test_the_extension_is_built_where_a_compiler_is():
    # pip builds it where a C compiler is: a skipped fused suite must not hide a failed build
    if shutil.which("cc") or shutil.which("gcc"):
        assert rbf_fused.available()


@needs_extension
@pytest.mark.parametrize(
    "overrides, message",
    [(("learner.kernel=fused", "num_envs=2"),
      r"learner\.kernel='?fused'?.*allowed: torch or auto when num_envs > 1")],
    ids=["num_envs"],
)  # fmt: skip
def test_what_the_fused_kernel_does_not_run_is_refused_in_one_line(overrides, message):
    with pytest.raises(ConfigError, match=message):
        build(train_config(*overrides))


def test_without_the_extension_fused_is_refused_in_one_line(monkeypatch):
    # an install without a C compiler: the package works, kernel=fused names what it needs
    monkeypatch.setattr(rbf_fused.rbf_fused_kernels, "EXTENSION", "learners._not_built")
    assert not rbf_fused.available()
    with pytest.raises(ConfigError, match=r"learner\.kernel.*fused needs its C extension"):
        build(train_config("learner.kernel=fused"))
    assert build(train_config())[1].kernel == "torch"  # auto: the torch kernel, needing nothing


@needs_extension
def test_arrays_of_another_batch_are_refused_before_the_c_reads_them():
    # the C passes read without bounds: a batch of another size must not reach them
    learner = build(train_config("learner.kernel=fused", "num_seeds=2"))[1]
    td = TensorDict({"observation": torch.zeros(3, 2, dtype=torch.float64)}, batch_size=[3])
    with pytest.raises(ValueError, match="observation holds 6 numbers; this learner's 4"):
        learner.act(td)


@needs_extension
def test_a_stale_build_is_refused_in_one_line(monkeypatch):
    # the Python mirror of the C struct and the built library disagree: refused, not run
    class Longer(rbf_fused.rbf_fused_kernels.Kernel):
        _fields_ = [("extra", ctypes.c_double)]

    monkeypatch.setattr(rbf_fused.rbf_fused_kernels, "Kernel", Longer)
    with pytest.raises(ConfigError, match=r"learner\.kernel.*another version.*rebuild"):
        build(train_config("learner.kernel=fused"))

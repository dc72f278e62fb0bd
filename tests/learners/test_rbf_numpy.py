"""learner.kernel=numpy: the paper's step in numpy, against the torch kernel it mirrors."""

from __future__ import annotations

from copy import deepcopy

import pytest
import torch

from framework.errors import ConfigError
from framework.trainer import build, train
from tests.conftest import train_config


@pytest.mark.parametrize(
    "overrides",
    [(), ("learner.failure_value=reinit", "learner.failure_penalty=0.5"),
     ("learner.failure_value=next", "learner.clip_action=false"), ("learner.action_offset=lqr",)],
    ids=["paper", "reinit", "next", "residual"],
)  # fmt: skip
def test_the_numpy_kernel_learns_what_the_torch_kernel_learns(overrides):
    # the same equations: the same failures, and weights equal up to rounding (torch fuses
    # some multiply-adds into one rounding, numpy does not), over 3 members × 20 s
    over = ("num_seeds=3", "seed=40", "sim_time=20", "log.members=3", *overrides)
    ref, fast = train(train_config(*over)), train(train_config(*over, "learner.kernel=numpy"))
    assert fast.failure_steps == ref.failure_steps
    assert sum(map(len, ref.failure_steps)) > 0 or "learner.action_offset=lqr" in overrides
    for name in ("critic_weight", "actor_weight"):
        a, b = getattr(ref.learner, name), getattr(fast.learner, name)
        assert a.abs().max() > 1e-3  # it learnt something
        torch.testing.assert_close(b, a, rtol=0, atol=1e-9)
    torch.testing.assert_close(fast.log, ref.log, rtol=0, atol=1e-9)


def test_the_numpy_kernel_resumes_bit_for_bit(tmp_path):
    over = ("sim_time=2", "learner.kernel=numpy")
    full = train(train_config(*over))
    saved = []  # a checkpoint holds the live buffers: copied when it is made
    train(
        train_config(*over, "checkpoint_every=70"),
        on_checkpoint=lambda c: saved.append(deepcopy(c)),
    )
    resumed = train(train_config(*over), resume=saved[0])
    assert torch.equal(full.learner.critic_weight, resumed.learner.critic_weight)
    assert torch.equal(full.learner.actor_weight, resumed.learner.actor_weight)


@pytest.mark.parametrize(
    "overrides, message",
    [(("learner.kernel=jax",), r"learner\.kernel='?jax'?.*allowed: torch, numpy"),
     (("learner.kernel=numpy", "learner.critic_trace=0.5"),
      r"learner\.kernel='?numpy'?.*allowed: torch when learner\.critic_trace is set"),
     (("learner.kernel=numpy", "num_envs=2"),
      r"learner\.kernel='?numpy'?.*allowed: torch when num_envs > 1")],
    ids=["unknown", "trace", "num_envs"],
)  # fmt: skip
def test_unsupported_kernels_are_refused_in_one_line(overrides, message):
    with pytest.raises(ConfigError, match=message):
        build(train_config(*overrides))

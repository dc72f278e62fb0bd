"""learner.kernel=numpy: the paper's step in numpy, against the torch kernel it mirrors."""

from __future__ import annotations

import pytest

from framework.errors import ConfigError
from framework.trainer import build
from tests.conftest import train_config
from tests.learners.kernel_checks import assert_learns_like_torch, assert_resumes_bit_for_bit


@pytest.mark.parametrize(
    "overrides",
    [(), ("learner.failure_value=reinit", "learner.failure_penalty=0.5"),
     ("learner.failure_value=next", "learner.clip_action=false"), ("learner.action_offset=lqr",)],
    ids=["paper", "reinit", "next", "residual"],
)  # fmt: skip
def test_the_numpy_kernel_learns_what_the_torch_kernel_learns(overrides):
    assert_learns_like_torch("numpy", overrides)


def test_the_numpy_kernel_resumes_bit_for_bit():
    assert_resumes_bit_for_bit("numpy")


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

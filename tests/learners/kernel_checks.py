"""Checks shared by the opt-in RBF kernels' tests (``learner.kernel``): each against torch's."""

from __future__ import annotations

from copy import deepcopy

import torch

from framework.trainer import train
from tests.conftest import train_config


def assert_learns_like_torch(kernel: str, overrides: tuple[str, ...]) -> None:
    """The same equations: the same failures, and weights, log and TD moments equal up to
    rounding (the kernels sum in other orders and fuse no multiply-add), 3 members × 20 s."""
    over = ("num_seeds=3", "seed=40", "sim_time=20", "log.members=3", *overrides)
    ref, fast = train(train_config(*over)), train(train_config(*over, f"learner.kernel={kernel}"))
    assert fast.failure_steps == ref.failure_steps
    assert sum(map(len, ref.failure_steps)) > 0 or "learner.action_offset=lqr" in overrides
    for name in ("critic_weight", "actor_weight"):
        a, b = getattr(ref.learner, name), getattr(fast.learner, name)
        assert a.abs().max() > 1e-3  # it learnt something
        torch.testing.assert_close(b, a, rtol=0, atol=1e-9)
    torch.testing.assert_close(fast.log, ref.log, rtol=0, atol=1e-9)
    if ref.td_moments is not None:
        assert fast.td_moments is not None
        for name in ("a", "b", "c"):
            a, b = getattr(ref.td_moments, name), getattr(fast.td_moments, name)
            torch.testing.assert_close(b, a, rtol=0, atol=1e-9)


def assert_resumes_bit_for_bit(kernel: str) -> None:
    """A run resumed from its step-70 checkpoint ends with the uninterrupted run's weights."""
    over = ("sim_time=2", f"learner.kernel={kernel}")
    full = train(train_config(*over))
    saved = []  # a checkpoint holds the live buffers: copied when it is made
    train(
        train_config(*over, "checkpoint_every=70"),
        on_checkpoint=lambda c: saved.append(deepcopy(c)),
    )
    resumed = train(train_config(*over), resume=saved[0])
    assert torch.equal(full.learner.critic_weight, resumed.learner.critic_weight)
    assert torch.equal(full.learner.actor_weight, resumed.learner.actor_weight)
    assert resumed.failure_steps == full.failure_steps

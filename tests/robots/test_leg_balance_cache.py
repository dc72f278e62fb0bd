"""leg_balance's kinematics cache across a loop's re-initialisations: the same numbers as
computing every state anew, and the patch taken only where it applies."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from framework.config import compose_train_config
from framework.trainer import build


def _loop(batch: int, steps: int, patch: bool, starts: str = "fixed"):
    """(reward, failure, sensors) of each step of a loop that re-initialises what fails, and
    how often the cache was patched."""
    cfg = compose_train_config([f"num_seeds={batch}", "log.progress=false", "robot=leg_balance",
                                "learner=ppo", f"starts.mode={starts}"])  # fmt: skip
    env, _ = build(cfg)
    robot, patched = env.robot, []
    compute = robot._patched
    robot._patched = lambda *a: (patched.append(1) if (out := compute(*a)) else None) or out
    if not patch:
        robot._patched = lambda *a: None
    g = torch.Generator().manual_seed(batch)
    q, v = env.q_init.clone(), env.v_init.clone()
    _, _, tau_up = robot.equilibrium()
    out = []
    for _ in range(steps):
        tau = torch.from_numpy(tau_up) + 20 * (torch.rand(batch, 3, generator=g) - 0.5)
        q, v, reward, failed = env.transition(q, v, tau.double())
        out.append((reward.clone(), failed.clone(), env.last_sensors.clone()))
        if failed.any():
            q, v = env.reinit(q, v, failed)
    return out, len(patched)


@pytest.mark.parametrize("batch", [1, 96])
def test_reinitialised_rows_give_the_same_numbers_as_computing_anew(batch):
    got, patches = _loop(batch, 60, patch=True)
    expected, _ = _loop(batch, 60, patch=False)
    for a, b in zip(got, expected, strict=True):
        assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
    assert sum(int(step[1].sum()) for step in got) > 0  # members failed and were re-initialised
    # with one robot a failure changes every row: computed anew; with 96 the cache is patched
    assert (patches > 0) == (batch > 1)


def test_random_starts_are_computed_anew():
    _, patches = _loop(32, 30, patch=True, starts="uniform")
    assert patches == 0


def test_patch_refuses_other_states():
    cfg = compose_train_config(["num_seeds=8", "log.progress=false", "robot=leg_balance",
                                "learner=ppo"])  # fmt: skip
    robot = build(cfg)[0].robot
    q = np.tile(robot.q_up, (8, 1))
    before = robot._tilt_and_com(q)
    moved = q.copy()
    moved[3] += 0.01  # not the re-initial state
    assert robot._patched(moved, q, before) is None
    assert robot._patched(q[:4], q, before) is None  # another batch size
    start = q.copy()
    start[3] = robot._reinit[:3]
    cos_tilt, com = robot._patched(start, q, before)
    expected = robot._tilt_and_com(start)
    assert np.array_equal(cos_tilt, expected[0]) and np.array_equal(com, expected[1])

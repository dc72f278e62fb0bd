"""The trainer's per-step log, held in blocks: the same numbers as rows written at each step."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from framework import step_log
from framework.step_log import StepLog
from framework.trainer import train
from tests.conftest import train_config

# every learner, and the rows a run adds: sensors (leg_balance), pushes, a divergence
RUNS = {
    "rbf torch": ["sim_time=4"],
    "rbf fused": ["sim_time=4", "learner.kernel=fused"],
    "rbf pushes": ["sim_time=4", "pushes.rate=3.0", "pushes.size=[0.4]"],
    "mlp": ["experiment=pendulum_mlp", "sim_time=3"],
    "ppo": ["experiment=pendulum_ppo", "sim_time=3"],
    "lqr": ["experiment=lqr_pendulum", "sim_time=3"],
    "leg residual": ["experiment=leg_balance_residual", "sim_time=1"],
    "diverging": ["sim_time=2", "env.max_acceleration=1.0"],
}


@pytest.mark.parametrize("name", RUNS)
def test_held_rows_are_the_rows_written_at_once(name, monkeypatch):
    # three members all logged: held and written in blocks (of 7 steps here, so that a run
    # crosses many); member 0 alone logged: written at each step. The learners' numbers must
    # not change between a step and its block's write (no key written in place).
    monkeypatch.setattr(step_log, "BLOCK", 7)
    overrides = [*RUNS[name], "num_seeds=3", "seed=5"]
    held = train(train_config(*overrides, "log.members=3"))
    at_once = train(train_config(*overrides, "log.members=1"))
    assert held.log.shape[1] == 3 and at_once.log.shape[1] == 1
    assert torch.equal(held.failures, at_once.failures)
    a, b = held.log[:, :1].numpy(), at_once.log.numpy()
    assert np.array_equal(a, b, equal_nan=True)
    assert (a[:, 0] != 0).any(-1).all()  # every step's row written (the log starts at zeros)
    if name == "diverging":
        assert held.diverged.sum() > 0


def checkpoint_bytes(payload: dict) -> int:
    """The size of a checkpoint as torch.save writes it."""
    buf = io.BytesIO()
    torch.save(payload, buf)
    return len(buf.getvalue())


def test_a_checkpoint_sees_every_step_before_it_in_the_record_file(tmp_path):
    from framework.record import LOG_NAME

    logs, sizes = [], []

    def on_checkpoint(c):
        logs.append(np.load(tmp_path / LOG_NAME))  # the file as a killed run would leave it
        # each failure's step is kept (a few bytes a failure, not a row a step): left out here
        state = {k: v for k, v in c["state"].items() if k != "failure_steps"}
        sizes.append(checkpoint_bytes({**c, "state": state}))

    cfg = train_config("sim_time=3", "num_seeds=2", "log.members=2", "checkpoint_every=100")
    result = train(cfg, on_checkpoint=on_checkpoint, record_dir=tmp_path)
    assert len(logs) == 2 and "log" not in result.final_checkpoint["state"]
    for i, log in enumerate(logs):
        done = 100 * (i + 1)
        assert np.array_equal(log[:done], result.log[:done].numpy())  # each step taken, on disk
        assert not log[done:].any()  # and none after
    assert np.array_equal(np.load(tmp_path / LOG_NAME), result.log.numpy())
    assert sizes[0] == sizes[1]  # a checkpoint's size does not grow with the steps taken


def test_checkpoint_size_does_not_grow_with_the_run_length():
    # item 7 of issue 29: the per-step log was inside every checkpoint (24.6 MB for a 1200 s
    # 3-seed run); now a checkpoint holds the loop's state and the number of rows written
    def size(sim_time: str) -> int:
        cfg = train_config(f"sim_time={sim_time}", "num_seeds=3", "log.members=3")
        return checkpoint_bytes(train(cfg).final_checkpoint)

    short, long = size("1"), size("8")
    assert long < short * 1.05  # 8 times the steps: about the same bytes (not 8 times)


def test_rows_of_some_robots_are_selected_before_they_are_written():
    log = np.zeros((2, 2, 3))
    rows = StepLog(log, robots=6, every=3)  # 2 members × 3 robots: robots 0 and 3 logged
    x = torch.arange(12, dtype=torch.float64).view(6, 2)
    rows.add(0, (x, torch.tensor([True, False, False, False, False, False])))
    assert log[0].tolist() == [[0.0, 1.0, 1.0], [6.0, 7.0, 0.0]]

"""The trainer's per-step log, written in blocks of steps.

Each control step adds one row per logged robot: x, u, V̂, δ, σ, (sensors), (push), failure,
divergence (:func:`framework.trainer.log_columns`). Where the log holds every robot (one
robot per member, all logged: the paper's run), a step keeps references to its tensors and
every :data:`BLOCK` steps one ``torch.stack`` per column writes them all: at B = 1 that is a
tenth of the cost of converting and concatenating each step's nine one-number tensors (12 µs,
against a 42 µs step of the plain numpy loop). Where only some robots are logged, each step
writes its rows at once: the rows selected first, so that nothing of the others is copied.

The tensors a step hands over must not be written in place afterwards: the learners' keys
(``state_value``, ``td_error``, ``noise_std``, ``action``) are new tensors each step
(:class:`framework.learner.Learner`; tests/framework/test_step_log.py checks every learner).
"""

from __future__ import annotations

import numpy as np
import torch

BLOCK = 256
"""Steps held before they are written (at most ~20 KB per robot and block)."""


class StepLog:
    """Writes rows into ``log`` [steps, m, columns] (a numpy view of the run's log tensor).

    Args:
        log: the log, written in place.
        robots: B·K, the robots a step's tensors hold.
        every: K, the robots per member; the log holds robot 0 of members 0 … m − 1.
    """

    def __init__(self, log: np.ndarray, robots: int, every: int):
        self.log = log
        self.m = log.shape[1]
        self.every_row = self.m == robots
        self.rows = slice(0, self.m * every, every)
        self._first, self._held = 0, []

    def add(self, k: int, tensors: tuple[torch.Tensor, ...]) -> None:
        """Step k's columns, each [B·K] or [B·K, w], in log order."""
        if not self.m:
            return
        if not self.every_row:  # only the logged robots' rows, now
            row = [x.numpy()[self.rows] for x in tensors]
            np.concatenate([x if x.ndim == 2 else x[:, None] for x in row], axis=1,
                           out=self.log[k])  # fmt: skip
            return
        if not self._held:
            self._first = k
        self._held.append(tensors)
        if len(self._held) == BLOCK:
            self.flush()

    def flush(self) -> None:
        """Write the held steps (before anything reads the log: a checkpoint, the loop's end)."""
        held, self._held = self._held, []
        if not held:
            return
        out = self.log[self._first : self._first + len(held)]
        col = 0
        for j in range(len(held[0])):
            x = torch.stack([step[j] for step in held]).numpy()  # [steps, B] or [steps, B, w]
            w = 1 if x.ndim == 2 else x.shape[2]
            out[:, :, col : col + w] = x.reshape(len(held), self.m, w)
            col += w

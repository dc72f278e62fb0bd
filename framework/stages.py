"""Where a training loop's time goes: wall time per stage, accumulated lap by lap."""

from __future__ import annotations

import time
from collections import defaultdict

STAGES = ("learner", "physics", "logging", "loop")
"""The stages :func:`framework.trainer.train` reports to a :class:`StageTimer`: the learner's
act and update, the env's transition with its divergence test and re-initialisation, the
per-step record (log row, quantiles, sums over the last 5 s), and the rest of the loop."""


class StageTimer:
    """``lap(stage)`` adds the time since the previous lap (or since :meth:`start`) to stage."""

    def __init__(self):
        self.seconds: dict[str, float] = defaultdict(float)
        self._last = time.perf_counter()

    def start(self) -> None:
        """Start the first lap now."""
        self._last = time.perf_counter()

    def lap(self, stage: str) -> None:
        """Charge the time since the last lap to ``stage``."""
        now = time.perf_counter()
        self.seconds[stage] += now - self._last
        self._last = now

"""The paper's experiment, checked by statistics against its published 100-seed table.

docs/results/paper_pendulum_seeds.json holds the table's per-seed outcomes (seeds 0–99). A
run of other seeds, or of another implementation (``learner.kernel=fused``: the same equations,
its sums in another order), is the same experiment if its success count lies in the binomial
band of the table's success rate and its failure counts pass a two-sample Kolmogorov–Smirnov
test against the table's, both at α = 0.001. Bit-for-bit checks stay where one implementation
is pinned on purpose: member == solo and resume.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from framework.trainer import train
from learners import rbf_fused
from tests.conftest import train_config

TABLE = json.loads(
    (Path(__file__).parents[2] / "docs/results/paper_pendulum_seeds.json").read_text()
)
ALPHA = 1e-3


def binomial_band(n: int, p: float, alpha: float = ALPHA) -> tuple[int, int]:
    """The central 1 − α band [lo, hi] of Binomial(n, p) successes."""
    cdf = np.cumsum([math.comb(n, k) * p**k * (1 - p) ** (n - k) for k in range(n + 1)])
    lo = int(np.searchsorted(cdf, alpha / 2, side="right"))
    hi = int(np.searchsorted(cdf, 1 - alpha / 2, side="left"))
    return lo, hi


def ks_statistic(a, b) -> float:
    """sup |F_a − F_b| of two samples' empirical CDFs."""
    a, b = np.sort(a), np.sort(b)
    x = np.concatenate((a, b))
    fa = np.searchsorted(a, x, side="right") / len(a)
    fb = np.searchsorted(b, x, side="right") / len(b)
    return float(np.abs(fa - fb).max())


def ks_critical(n: int, m: int, alpha: float = ALPHA) -> float:
    """The asymptotic two-sample KS critical value c(α)·√((n + m)/(n m))."""
    return math.sqrt(-math.log(alpha / 2) / 2) * math.sqrt((n + m) / (n * m))


def assert_like_the_table(failures: list[int], success: list[bool]) -> None:
    """Success count within the table's binomial band; failure counts pass the KS test."""
    lo, hi = binomial_band(len(success), TABLE["success_rate"])
    assert lo <= sum(success) <= hi, (sum(success), (lo, hi))
    d = ks_statistic(failures, TABLE["failures"])
    assert d <= ks_critical(len(failures), len(TABLE["failures"])), d


def test_the_checks_tell_a_learner_that_never_balances_from_the_paper_one():
    # a zero actor fails about every 1.2 s (~100 times in 120 s), seed after seed: narrow
    assert binomial_band(20, 0.1) == (0, 7) and binomial_band(100, 0.1) == (2, 21)
    never = [100 + k % 7 for k in range(20)]
    assert ks_statistic(never, TABLE["failures"]) > ks_critical(20, 100)
    assert ks_statistic(TABLE["failures"][::5], TABLE["failures"]) < ks_critical(20, 100)


KERNELS = ["torch", pytest.param("fused", marks=pytest.mark.skipif(
    not rbf_fused.available(), reason="the fused kernel's C extension is not built"))]  # fmt: skip


@pytest.mark.parametrize("kernel", KERNELS)
def test_twenty_unseen_seeds_fail_and_succeed_as_the_published_table(kernel):
    r = train(train_config("num_seeds=20", "seed=5000", "eval.enabled=false", "log.members=1",
                           f"learner.kernel={kernel}"))  # fmt: skip
    assert r.cfg.sim_time == 120.0 and r.cfg.learner.gamma == 0.8  # the paper's run
    assert_like_the_table(r.failures.tolist(), r.success())


@pytest.mark.slow
@pytest.mark.parametrize("kernel", KERNELS)
def test_the_published_table_is_re_measured_on_its_own_seeds(kernel):
    r = train(train_config("num_seeds=100", "eval.enabled=false", "log.members=1",
                           f"learner.kernel={kernel}"))  # fmt: skip
    assert_like_the_table(r.failures.tolist(), r.success())

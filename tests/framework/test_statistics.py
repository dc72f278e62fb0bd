"""Many seeds at once: quantile bands, histogram and summary statistics."""

from __future__ import annotations

import statistics

import torch

from framework.outputs import summarize, write_run
from framework.run_result import STAT_QUANTILES, STAT_SIGNALS
from framework.trainer import train
from tests.conftest import train_config


def test_stats_are_quantiles_over_members_at_each_recorded_step():
    r = train(train_config("sim_time=2", "num_seeds=6", "log.members=6", "log.stats_every=10"))
    assert r.stats.shape == (20, len(STAT_SIGNALS), len(STAT_QUANTILES))
    value_col = 3  # x, x_dot, u, value, …
    for row, k in ((0, 0), (7, 70)):
        expected = torch.quantile(r.log[k, :, value_col], torch.tensor(STAT_QUANTILES).double())
        torch.testing.assert_close(r.stats[row, STAT_SIGNALS.index("value")], expected)
        abs_x = torch.quantile(r.log[k, :, 0].abs(), torch.tensor(STAT_QUANTILES).double())
        torch.testing.assert_close(r.stats[row, STAT_SIGNALS.index("abs_q")], abs_x)


def test_summary_quantiles_and_outputs(tmp_path):
    r = train(train_config("sim_time=3", "num_seeds=5", "seed=40"))
    s = summarize(r, {})
    f = r.failures.tolist()
    assert s["failures_median"] == statistics.median(f)
    assert s["failures_q10"] <= s["failures_median"] <= s["failures_q90"]
    assert s["final_value_median"] == statistics.median(r.final_value.tolist())
    write_run(r, tmp_path, {})
    for name in ("seed_bands.png", "failures_histogram.png"):
        assert (tmp_path / "figures" / name).read_bytes()[:4] == b"\x89PNG"
    header = (tmp_path / "stats.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["time", "value_q10", "value_q50", "value_q90"]


def test_single_seed_has_no_band_outputs(tmp_path):
    r = train(train_config("sim_time=1"))
    write_run(r, tmp_path, {})
    assert r.stats is None and not (tmp_path / "stats.csv").exists()
    assert not (tmp_path / "figures" / "seed_bands.png").exists()

"""The CEM oracle (framework/control/oracle.py): it finds starts the LQR loses and is seeded."""

from __future__ import annotations

from framework.control.oracle import OracleConfig, oracle_basin
from framework.trainer import build
from tests.conftest import train_config


def test_the_search_holds_leg_balance_starts_its_lqr_loses_and_repeats_by_seed():
    cfg = train_config("robot=leg_balance", "learner=ppo", "eval.samples=32")
    env, _ = build(cfg)
    search = OracleConfig(population=32, iterations=4)
    out = oracle_basin(env, cfg.eval, search)
    assert out["oracle_starts"] == 32 and out["oracle"]["population"] == 32
    assert out["basin_oracle"] > out["basin_oracle_lqr"] > 0.5  # the ZMP bound: LQR loses some
    assert oracle_basin(env, cfg.eval, search) == out

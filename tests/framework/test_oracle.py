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


def test_on_test_plants_the_search_knows_each_plant_and_at_scale_zero_is_the_nominal_search():
    """perturbed_oracle searches on each test plant: at scale 0 (the model, no latency) it is
    the nominal search start for start; on heavier plants 5 periods late the LQR holds less."""
    import dataclasses

    from framework.control.robustness import perturbed_oracle, scaled
    from framework.plant import PlantConfig

    cfg = train_config("robot=leg_balance", "learner=ppo", "eval.samples=24")
    env, _ = build(cfg)
    search = OracleConfig(population=8, iterations=2)
    heavy = PlantConfig(mass=[1.3, 1.5], latency=0.05, plants=2)
    nominal = oracle_basin(env, cfg.eval, search)
    at_zero = perturbed_oracle(env, dataclasses.replace(cfg.eval, perturb=scaled(heavy, 0.0)),
                               search)  # fmt: skip
    assert at_zero["oracle_plants"] == 2
    assert at_zero["basin_perturbed_oracle_each"] == [nominal["basin_oracle"]] * 2
    assert at_zero["basin_perturbed_oracle_lqr_each"] == [nominal["basin_oracle_lqr"]] * 2
    on = perturbed_oracle(env, dataclasses.replace(cfg.eval, perturb=heavy), search, count=1)
    assert on["oracle_plants"] == 1
    assert on["basin_perturbed_oracle_lqr"] < nominal["basin_oracle_lqr"]
    assert on["basin_perturbed_oracle"] >= on["basin_perturbed_oracle_lqr"]


def test_the_search_around_a_given_controller_is_the_search_around_it():
    """around=(name, controller): corrections to that controller; around the LQR itself, the
    default search number for number, under the given name."""
    from framework.control.lqr import lqr_controller

    cfg = train_config("robot=leg_balance", "learner=ppo", "eval.samples=16")
    env, _ = build(cfg)
    search = OracleConfig(population=8, iterations=2)
    default = oracle_basin(env, cfg.eval, search)
    lqr = lqr_controller(env.robot, env.dt)
    around = oracle_basin(env, cfg.eval, search, around=("member", lqr))
    assert around["oracle_around"] == "member" and default["oracle_around"] == "lqr"
    assert around["basin_oracle"] == default["basin_oracle"]
    assert around["basin_oracle_member"] == default["basin_oracle_lqr"]

"""The basin on mismatched plants (eval.perturb, pinrl-eval --perturb): exact at the nominal
model, a member's plants its own, the CLI's outputs and its bad input."""

from __future__ import annotations

import dataclasses
import json
import subprocess

import pytest

from framework.config import EvalConfig
from framework.control.evaluation import evaluate
from framework.control.robustness import perturbed_basin, scaled
from framework.plant import PlantConfig
from framework.trainer import build
from tests.conftest import train_config
from tests.framework.test_cli import run
from tests.framework.test_evaluation import PINRL_EVAL, HoldWithin

BOX = dict(low=[-0.25, -0.5], high=[0.25, 0.5], starts="grid", grid_points=7)
WIDE = PlantConfig(mass=[0.6, 1.4], com=[0.8, 1.2], damping=[0, 0.3], gain=[0.7, 1.0],
                   latency=0.02, noise=0.02)  # fmt: skip


def learner_for(seeds: int, first: int, limits: list[float]):
    env, learner = build(train_config(f"num_seeds={seeds}", f"seed={first}"))
    return env, HoldWithin(learner.env_info, limits)


def test_at_scale_zero_the_perturbed_basin_is_the_nominal_one():
    env, learner = learner_for(2, 0, [0.12, 0.2])
    cfg = EvalConfig(**BOX, perturb=dataclasses.replace(scaled(WIDE, 0.0), plants=2))
    nominal = evaluate(env, learner, cfg)
    out = perturbed_basin(env, learner, cfg).summary()
    assert out["basin_perturbed"] == nominal.basin.tolist()
    assert out["basin_perturbed_lqr"] == nominal.basin_lqr


def test_mismatched_plants_cost_the_hand_built_controller_starts_alike_alone_and_in_a_batch():
    """The wide plants (masses ±40 %, friction, weaker actuators, 2 periods late, noisy) lose
    starts the nominal model holds; member 1's test (plants, noise) is the same alone."""
    env, learner = learner_for(2, 0, [0.12, 0.2])
    cfg = EvalConfig(**BOX, perturb=dataclasses.replace(WIDE, plants=3))
    batch = perturbed_basin(env, learner, cfg)
    nominal = evaluate(env, learner, cfg)
    assert batch.held.shape == (3, 2) and batch.held_reference.shape == (3,)
    assert (batch.held.mean(0) < nominal.basin).all()
    assert batch.held_reference.mean() < nominal.basin_lqr
    env1, alone = learner_for(1, 1, [0.2])
    one = perturbed_basin(env1, alone, cfg)
    assert one.held[:, 0].tolist() == batch.held[:, 1].tolist()
    assert one.held_reference.tolist() == batch.held_reference.tolist()
    s = batch.summary()
    assert s["eval_perturb"]["latency"] == 0.02 and s["eval_perturb"]["plants"] == 3
    ratio = [a / s["basin_perturbed_lqr"] for a in s["basin_perturbed"]]
    assert s["basin_perturbed_vs_lqr"] == pytest.approx(ratio)


def test_scaled_ranges_move_about_the_nominal_values():
    half = scaled(WIDE, 0.5)
    assert half.mass == pytest.approx([0.8, 1.2]) and half.damping == pytest.approx([0, 0.15])
    assert half.noise == pytest.approx(0.01) and half.latency == 0.02
    assert scaled(WIDE, 0.0).latency == 0.0 and dataclasses.replace(WIDE) == scaled(WIDE, 1.0)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("perturb")
    proc = run(tmp, "sim_time=0.5", "log.progress=false", f"hydra.run.dir={tmp / 'run'}",
               "log.figures=false")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return tmp / "run"


def test_pinrl_eval_perturb_writes_each_scale_and_the_figure(finished, tmp_path):
    out = tmp_path / "eval"
    args = ["--grid-points", "5", "--perturb", "mass=0.8,1.2", "latency=0.01", "--plants", "2",
            "--scales", "0", "1", "--out", str(out)]  # fmt: skip
    proc = subprocess.run([PINRL_EVAL, str(finished), *args], capture_output=True, text=True,
                          timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    e = json.loads((out / "eval.json").read_text())
    assert [r["perturb_scale"] for r in e["perturbed"]] == [0.0, 1.0]
    assert e["perturbed"][0]["basin_perturbed"] == e["basin"]  # scale 0: the nominal model
    assert e["eval_perturb"] == {"mass": [0.8, 1.2], "latency": 0.01, "plants": 2, "seed": 0}
    assert e["basin_perturbed"] == e["perturbed"][1]["basin_perturbed"]
    assert (out / "robustness.png").read_bytes()[:4] == b"\x89PNG"
    table = (out / "robustness.md").read_text()
    assert "| 1 | mass [0.8, 1.2], latency 0.01 |" in table and "pinrl-eval " in table
    assert "perturbed × 1 (mass [0.8, 1.2], latency 0.01)" in proc.stdout


@pytest.mark.parametrize(
    "args, expected",
    [
        (["--perturb", "weight=2"], "--perturb 'weight=2' is invalid; allowed: FIELD=VALUE"),
        (["--perturb", "mass=0,1"], "--perturb mass=[0.0, 1.0] is invalid; allowed: [low, high]"),
        (["--perturb", "mass=0.5,1.5", "--scales", "3"], "--perturb mass=[-0.5, 2.5] is invalid"),
        (["--perturb", "latency=0.005"], "--perturb latency=0.005 is invalid; allowed: a whole"),
        (["--perturb", "links=elbow", "mass=0.9,1"], "--perturb links=['elbow'] is invalid"),
        (["--scales", "1"], "--scales is invalid without --perturb"),
        (["--perturb", "noise=0.1", "--plants", "0"], "--plants=0 is invalid; allowed: an integ"),
        (["--perturb", "noise=x"], "--perturb 'noise=x' is invalid; allowed: numbers"),
    ],
)
def test_pinrl_eval_perturb_bad_input_is_one_line_and_writes_nothing(finished, args, expected):
    before = sorted(p.name for p in finished.rglob("*"))
    proc = subprocess.run([PINRL_EVAL, str(finished), *args], capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and expected in lines[0], proc.stderr
    assert sorted(p.name for p in finished.rglob("*")) == before


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--oracle", "--oracle-population", "1"], "--oracle-population=1"),
        (["--oracle", "--oracle-plants", "0"], "--oracle-plants=0"),
        (["--oracle-member", "0"], "--oracle-member is invalid without --oracle"),
        (["--oracle", "--oracle-member", "9"], "--oracle-member=9 is invalid; allowed: 0"),
    ],
)
def test_pinrl_eval_oracle_bad_input_is_one_line(finished, args, expected):
    proc = subprocess.run([PINRL_EVAL, str(finished), *args], capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and expected in lines[0], proc.stderr

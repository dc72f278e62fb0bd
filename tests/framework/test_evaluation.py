"""The evaluation: basin against hand-computed cases, the LQR's kick bound, summary, pinrl-eval."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from framework.config import EvalConfig
from framework.control.evaluation import evaluate
from framework.control.rollout import closed_loop
from framework.learner import Learner
from framework.trainer import build
from tests.conftest import train_config
from tests.framework.test_cli import run

PINRL_EVAL = str(Path(sys.executable).with_name("pinrl-eval"))
G = 9.81


class HoldWithin(Learner):
    """Member b holds exactly the pendulum starts at rest with |x| < c_b: inside, gravity is
    cancelled and a critically damped PD pulls x monotonically to 0; outside, full torque
    pushes the pendulum over."""

    def __init__(self, info, limits: list[float]):
        super().__init__(None, info)
        self.c = torch.tensor(limits, dtype=torch.float64)

    def policy(self, obs: torch.Tensor) -> torch.Tensor:
        x, v = obs[..., 0], obs[..., 1]
        c = self.c.view(-1, *([1] * (x.dim() - 1)))
        hold = -G * torch.sin(x) - 16.0 * x - 8.0 * v  # ẍ = −16x − 8ẋ: a double pole at −4
        return torch.where(x.abs() < c, hold, 5.0 * torch.sign(x)).unsqueeze(-1)


def pendulum_env(num_seeds: int):
    env, learner = build(train_config(f"num_seeds={num_seeds}"))
    return env, learner.env_info


def test_basin_counts_exactly_the_starts_a_controller_holds():
    env, info = pendulum_env(2)
    learner = HoldWithin(info, [0.12, 0.07])
    # 11 starts at rest, x = −0.25, −0.2, …, 0.25: member 0 holds |x| ≤ 0.1 (5), member 1
    # |x| ≤ 0.05 (3); the LQR (u_max = 5 > g sin 0.25 = 2.43) holds all 11
    cfg = EvalConfig(low=[-0.25, 0.0], high=[0.25, 0.0], starts="grid")
    b = evaluate(env, learner, cfg)
    assert b.held.shape == (2, 11)
    assert b.basin.tolist() == pytest.approx([5 / 11, 3 / 11])
    assert b.basin_lqr == 1.0 and b.basin_vs_lqr.tolist() == pytest.approx([5 / 11, 3 / 11])
    x = b.starts.q[:, 0]
    assert torch.equal(b.held[0], x.abs() < 0.12) and torch.equal(b.held[1], x.abs() < 0.07)
    s = b.summary()
    assert s["basin"] == b.basin.tolist() and s["eval_starts"] == 11
    assert s["basin_median"] == pytest.approx(4 / 11)  # the median of two members: their mean


def test_lqr_recovers_from_kicks_up_to_the_energy_bound():
    # ½k² ≤ ∫₀^0.3 (u_max − g sin x) dx bounds the kick any controller with |u| ≤ 5 survives
    bound = math.sqrt(2 * (5 * 0.3 - G * (1 - math.cos(0.3))))  # 1.46 rad/s
    env, info = pendulum_env(1)
    cfg = EvalConfig(low=[0.0, 0.0], high=[0.0, 0.0], kicks=[1.0, 1.4, bound + 0.02])
    b = evaluate(env, HoldWithin(info, [0.0]), cfg)
    assert b.summary()["kick_recovered_lqr"] == [True, True, False]
    assert b.summary()["kick_recovered"] == [[False, False, False]]  # pushes over at once


def test_unrecorded_rollout_finds_the_same_first_failures_as_the_recorded_one():
    env, info = pendulum_env(1)
    learner = HoldWithin(info, [0.12])
    ctrl = lambda obs: learner.policy(obs[None])[0]  # noqa: E731
    q0 = torch.linspace(-0.25, 0.25, 11, dtype=torch.float64)[:, None]
    v0 = torch.linspace(-1, 1, 11, dtype=torch.float64)[:, None]
    from framework.control.closed_loops import evaluation_env

    big = evaluation_env(env, 11)
    a = closed_loop(big, ctrl, q0, v0, 300, record=True)
    b = closed_loop(big, ctrl, q0, v0, 300, record=False)
    assert torch.equal(a.first_failure, b.first_failure) and (b.first_failure >= 0).any()
    for n in range(11):
        t = a.trajectory(n)
        if n in (b.first_failure < 0).nonzero().flatten().tolist():
            assert t.failure_steps == []
        else:  # a failed robot is held where it was
            k = t.failure_steps[0]
            assert torch.equal(t.q[k + 1], t.q[-1])


def test_a_push_is_the_impulse_over_one_period_and_after_failure_resets_nothing():
    """closed_loop(push=(k, p)): p/dt over step k changes v by about M⁻¹p (the pendulum at
    rest upright, no torque); after_failure=P: the failed robot falls on, P steps, no reset."""
    from framework.control.closed_loops import evaluation_env

    env, _ = pendulum_env(1)
    big = evaluation_env(env, 1)
    zero = lambda obs: torch.zeros(len(obs), 1, dtype=torch.float64)  # noqa: E731
    q0, v0 = torch.zeros(1, 1, dtype=torch.float64), torch.zeros(1, 1, dtype=torch.float64)
    p = torch.tensor([0.01], dtype=torch.float64)
    inertia = 1.0  # m l² of the paper's pendulum (1 kg, 1 m)
    pushed = closed_loop(big, zero, q0, v0, 3, push=(1, p))
    assert pushed.v[1, 0, 0] == 0 and abs(pushed.v[2, 0, 0] - 0.01 / inertia) < 1e-3
    fell = closed_loop(big, zero, q0, v0, 2000, push=(1, p), after_failure=30)
    k = int(fell.first_failure[0])
    assert k > 1 and len(fell.q) == k + 1 + 30 + 1  # ended 30 steps past its failure
    assert fell.failed[:, 0].sum() == 1  # only the first failure is recorded
    assert (fell.q[k + 2 :, 0, 0].abs() > fell.q[k + 1, 0, 0].abs()).all()  # it fell further


def test_a_learner_without_a_policy_is_trained_but_not_evaluated():
    from framework.control.evaluation import evaluate_run
    from framework.trainer import train

    r = train(train_config("sim_time=0.1"))
    r.learner.policy = Learner.policy.__get__(r.learner)  # as a learner without one
    assert "no deterministic policy" in evaluate_run(r)["eval_skipped"]


def test_every_run_has_its_basin_in_summary_and_figure(tmp_path):
    proc = run(tmp_path, "sim_time=2", "log.progress=false", "eval.kicks=[1.0]")
    assert proc.returncode == 0, proc.stderr
    (run_dir,) = (tmp_path / "outputs" / "pendulum-rbf_actor_critic").iterdir()
    s = json.loads((run_dir / "summary.json").read_text())
    assert s["eval_starts"] == 121 and s["eval_box_high"] == [0.25, 1.0]
    assert 0 <= s["basin"][0] <= 1 and s["basin_lqr"] == pytest.approx(109 / 121)
    assert s["basin_vs_lqr"][0] <= 1 and s["kick_recovered_lqr"] == [True]
    assert (run_dir / "figures" / "basin.png").read_bytes()[:4] == b"\x89PNG"

    ev = subprocess.run([PINRL_EVAL, str(run_dir), "--grid-points", "5", "--kicks", "0.5"],
                        capture_output=True, text=True, timeout=120)  # fmt: skip
    assert ev.returncode == 0, ev.stderr
    e = json.loads((run_dir / "eval" / "eval.json").read_text())
    assert e["eval_starts"] == 25 and e["eval_kicks"] == [0.5] and e["seeds"] == [0]
    assert (run_dir / "eval" / "basin.png").is_file()

    st = subprocess.run([PINRL_EVAL, str(run_dir), "--grid-points", "5", "--strategy",
                         "--out", str(tmp_path / "strategy")], capture_output=True, text=True,
                        timeout=120)  # fmt: skip
    assert st.returncode == 0, st.stderr
    e = json.loads((tmp_path / "strategy" / "eval.json").read_text())
    drawn = (tmp_path / "strategy" / "strategy.png").is_file()
    # a figure exactly where the member holds a start the LQR loses (else one line says so)
    assert drawn == (e["strategy_start"] is not None)
    assert drawn or "holds no start the LQR loses: no strategy.png" in st.stdout


@pytest.mark.parametrize(
    "make,args,expected",
    [
        ("none", [], "is not a finished run (no summary.json)"),
        ("unfinished", [], "is not a finished run (no summary.json)"),
        ("run", ["--seconds", "0"], "--seconds=0.0 is invalid; allowed: a finite number"),
        ("run", ["--seconds", "0.5"], "--seconds=0.5 is invalid; allowed: ≥ 0.958 s (10 "),
        ("run", ["--low", "0.1"], "--low=[0.1] is invalid; allowed: 2 finite numbers"),
        ("run", ["--starts", "box"], "--starts='box' is invalid; allowed: auto, grid, sample"),
        ("run", ["--strategy", "--member", "3"], "--member=3 is invalid; allowed: 0 (num_seeds=1)"),
        (
            "run",
            ["--strategy", "--strategy-seconds", "0"],
            "--strategy-seconds=0.0 is invalid; allowed: > 0",
        ),
        ("run", ["--strategy", "--no-lqr"], "--no-lqr is invalid with --strategy"),
    ],
)
def test_pinrl_eval_bad_input_is_one_line_and_writes_nothing(
    tmp_path, make, args, expected, reliability
):
    run_dir = tmp_path / "run"
    if make == "unfinished":
        run_dir.mkdir()
        (run_dir / "checkpoint.pt").write_bytes(b"")
    if make == "run":
        proc = run(tmp_path, "sim_time=0.5", "log.progress=false", f"hydra.run.dir={run_dir}",
                   "log.figures=false")  # fmt: skip
        assert proc.returncode == 0, proc.stderr
    before = sorted(p.name for p in tmp_path.rglob("*"))
    proc = subprocess.run([PINRL_EVAL, str(run_dir), *args], capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and expected in lines[0], proc.stderr
    assert lines[0].startswith("pinrl-eval: error: ") and "Traceback" not in proc.stderr
    assert sorted(p.name for p in tmp_path.rglob("*")) == before
    reliability(f"`pinrl-eval` on {make} {' '.join(args)}".strip(), "exit 2, one line, nothing "
                "written", f"exit 2: {lines[0]}")  # fmt: skip


class HoldAt(Learner):
    """Holds the pendulum at rest at x = x*, not at the equilibrium x = 0: gravity cancelled,
    ẍ = −16(x − x*) − 8ẋ (a double pole at −4), so it never fails and never settles."""

    def __init__(self, info, target: float):
        super().__init__(None, info)
        self.target = target

    def policy(self, obs: torch.Tensor) -> torch.Tensor:
        x, v = obs[..., 0], obs[..., 1]
        return (-G * torch.sin(x) - 16.0 * (x - self.target) - 8.0 * v).unsqueeze(-1)


def test_a_controller_that_drifts_without_failing_holds_but_does_not_settle():
    # item 4 of issue 29: "held" meant only "did not fail"
    env, info = pendulum_env(1)
    cfg = EvalConfig(low=[-0.25, 0.0], high=[0.25, 0.0], starts="grid")  # 11 starts at rest
    drift = evaluate(env, HoldAt(info, 0.15), cfg)
    assert drift.basin.tolist() == [1.0]  # every start held: x → 0.15 without overshoot
    assert drift.basin_settled.tolist() == [0.0]  # none within 0.1 × 0.25 rad of x = 0
    assert drift.basin_settled_lqr == 1.0
    near = evaluate(env, HoldAt(info, 0.02), cfg)  # ends inside the 0.025 rad tolerance
    assert near.basin_settled.tolist() == [1.0]
    held = evaluate(env, HoldWithin(info, [0.12]), cfg)  # it settles every start it holds
    assert torch.equal(held.settled, held.held) and held.basin_settled.tolist() == [5 / 11]
    s = drift.summary()
    assert s["basin_settled"] == [0.0] and s["basin_settled_median"] == 0.0
    assert s["eval_settle_fraction"] == 0.1 and s["basin_settled_lqr"] == 1.0


def test_the_summary_records_the_horizon_simulated():
    env, info = pendulum_env(1)
    cfg = EvalConfig(low=[0.0, 0.0], high=[0.0, 0.0], seconds=1.004)
    s = evaluate(env, HoldWithin(info, [0.1]), cfg).summary()
    assert s["eval_steps"] == 100 and s["eval_seconds"] == 1.0  # 100 periods of 0.01 s


def test_a_horizon_shorter_than_the_robots_time_scale_is_refused(tmp_path, reliability):
    # item 4 of issue 29: eval.seconds=0.001 simulated one period and reported basin 1.0 for
    # members that failed 8 and 5 times
    from framework.control.horizon import min_horizon, time_scale
    from framework.errors import ConfigError

    env, info = pendulum_env(1)
    assert time_scale(env.robot)[0] == pytest.approx(1 / math.sqrt(G), rel=1e-3)  # √(l/g)
    shortest, _ = min_horizon(env.robot, env.dt)
    assert shortest == pytest.approx(3 / math.sqrt(G), rel=1e-3)  # 0.96 s
    with pytest.raises(ConfigError, match="eval.seconds"):
        evaluate(env, HoldWithin(info, [0.1]), EvalConfig(seconds=0.9))
    evaluate(env, HoldWithin(info, [0.1]), EvalConfig(seconds=1.0, starts="sample", samples=4))
    proc = run(tmp_path, "experiment=pendulum_mlp", "num_seeds=2", "eval.seconds=0.001",
               "sim_time=1")  # fmt: skip
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr
    assert lines[0].startswith("pinrl-train: error: eval.seconds=0.001") and "τ = 0.319" in lines[0]
    assert not (tmp_path / "outputs").exists()  # refused before anything was written
    reliability("`eval.seconds` shorter than the robot's time scale (0.001 s: one period)",
                "refused before training: exit 2, one line stating the rule",
                lines[0].split(": error: ")[1])  # fmt: skip


def test_an_evaluation_too_large_is_refused_before_training(tmp_path, reliability):
    # item 5 of issue 29: a grid over leg_balance's 6 entries, 11⁶ starts, was built after
    # training and died with a traceback
    proc = run(tmp_path, "experiment=leg_balance", "eval.starts=grid")
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr
    assert lines[0].startswith("pinrl-train: error: eval.starts=")
    assert "1,771,561 starts" in lines[0]
    assert not (tmp_path / "outputs").exists()
    reliability("`experiment=leg_balance eval.starts=grid` (11⁶ starts × members)",
                "refused before training: exit 2, one line with the count and the bound",
                lines[0].split(": error: ")[1])  # fmt: skip


def test_the_strategy_start_is_the_first_box_start_held_by_the_member_and_lost_by_the_lqr():
    from framework.control.strategy_plot import strategy_start

    env, info = pendulum_env(2)
    b = evaluate(env, HoldWithin(info, [0.12, 0.07]), EvalConfig(kicks=[0.5]))
    held = torch.zeros_like(b.held)
    held[0, [3, 7, 40]] = True
    held[1, -1] = True  # a kick start: not a box start
    b.members.held = held
    b.ref.held = torch.ones_like(b.ref.held)
    b.ref.held[7] = b.ref.held[40] = False
    assert strategy_start(b, 0) == 7 and strategy_start(b, 1) is None
    b.tested = torch.ones_like(held)
    b.tested[0, 7] = False  # a sampled member that was not tested from 7
    assert strategy_start(b, 0) == 40


def test_a_strategy_trace_reads_the_sensors_as_the_env_does():
    from framework.control.lqr import lqr_controller
    from framework.control.strategy_plot import traces
    from framework.trainer import build

    env, _ = build(train_config("experiment=leg_stand", "num_seeds=1", "eval.enabled=false"))
    q0, v0 = env.q_init[0], env.v_init[0]
    r = traces(env, lqr_controller(env.robot, env.dt), q0, v0, 0.2)
    assert r["failed"] == -1 and r["u"].shape == (20, 3) and len(r["t"]) == 20
    names = env.robot.sensor_names()
    tau = torch.from_numpy(env.joint_torques(r["u"][:1]))
    first = env.robot.sensors(q0[None], v0[None], tau).numpy()[0]
    assert np.allclose(r["sensors"][0], first, rtol=0, atol=1e-9)
    weight = -sum(y.mass for y in env.robot.model.inertias) * env.robot.model.gravity.linear[2]
    fz = r["sensors"][:, names.index("heel_fz")] + r["sensors"][:, names.index("toe_fz")]
    # the LQR holds it near upright: the foot carries its weight, ± its accelerations (4 %)
    assert np.allclose(fz, weight, rtol=0.05) and np.allclose(fz[-5:], weight, rtol=0.01)

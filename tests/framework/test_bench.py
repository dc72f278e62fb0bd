"""pinrl-bench and pinrl-gamma-study at a tiny size: they run and print/write their tables."""

from __future__ import annotations

import csv

from framework.tools import bench, gamma_study


def test_bench_prints_one_table_with_ratios(capsys):
    bench.main(["--sim-time", "0.1", "--batch", "4", "--env-batches", "1,70",
                "--env-steps", "4", "--repeat", "1", "--learner-steps", "4"])  # fmt: skip
    out = capsys.readouterr().out
    assert "| paper run, 0.1 s | 1 |" in out and "| paper run, 0.1 s | 4 |" in out
    assert "| LQR reference, 0.1 s | 4 |" in out
    assert "| leg_stand (batched, 5 ms steps) | 70 |" in out  # the contact table
    assert "| leg_stand (Pinocchio's ADMM robot by robot) | 70 |" in out
    assert "| paper run, learner.kernel=torch (the reference), 0.1 s | 4 |" in out
    assert "| 4-seed paper run, learner.kernel=torch (the reference) / 4-seed LQR run |" in out
    assert "| the same, with the fused kernel's extra set-up counted |" in out
    assert (
        "| one paper run / the numpy loop |" in out
        and "| 4-seed paper run / 4-seed LQR run |" in out
    )
    for kernel, b in ((k, b) for k in ("torch", "fused") for b in (1, 4)):
        # the stage table: every stage measured, summing to the loop's time
        (row,) = [line for line in out.splitlines() if line.startswith(f"| {kernel} | {b} | ")]
        loop, physics, learner, features, logging, rest, _ = map(
            float, row.strip("|").split("|")[2:]
        )
        assert min(physics, learner, logging, rest) > 0
        assert features > 0  # each kernel's own φ, timed alone
        assert abs(physics + learner + logging + rest - loop) < 0.01 * loop + 0.2
    env_rows = table(out, "| env stepping")
    rows = [line for line in env_rows if line.startswith("| pendulum |")]
    assert len(rows) == 2
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert float(cells[4].rstrip("×")) > 0  # pinrl / raw ratio
        assert cells[6] != "n/a"  # gymnasium ran
    for robot in ("leg_swing", "leg_balance"):  # the leg chain's physics, without gymnasium
        rows = [line for line in env_rows if line.startswith(f"| {robot} |")]
        assert len(rows) == 2 and all(float(r.split("|")[5].strip().rstrip("×")) > 0 for r in rows)
    # the plant table: each robot at the largest batch, on 16 plants and on a plant per robot
    plants = [[c.strip() for c in r.strip("|").split("|")] for r in table(out, "| randomised")]
    assert [r[:2] for r in plants] == [["pendulum", "70"], ["leg_balance", "70"]]
    assert all(float(r[4].rstrip("×")) > 0 and float(r[7].rstrip("×")) > 0 for r in plants)
    assert all(r[5] == "–" for r in plants)  # the ≤ 1.5× target is stated from B = 1024


def table(out: str, header: str) -> list[str]:
    """The body rows of the printed table whose header line starts with ``header``."""
    lines = out.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header)) + 2
    end = next((i for i in range(start, len(lines)) if not lines[i].startswith("| ")), len(lines))
    return lines[start:end]


def test_gamma_study_writes_table_and_figure(tmp_path):
    gamma_study.main(["--gammas", "0.7,0.9", "--seeds", "2", "--sim-time", "0.5",
                      "--out", str(tmp_path)])  # fmt: skip
    rows = list(csv.DictReader(open(tmp_path / "gamma_study.csv")))
    assert [float(r["gamma"]) for r in rows] == [0.7, 0.9]
    assert all(float(r["relative_condition"]) >= 1.0 for r in rows)
    assert (tmp_path / "gamma_study.png").read_bytes()[:4] == b"\x89PNG"
    assert "| 0.9 |" in (tmp_path / "gamma_study.md").read_text()


def test_ablation_prints_one_row_per_switch(tmp_path, capsys):
    from framework.tools import ablation

    ablation.main(["--seeds", "2", "--sim-time", "0.3", "--out", str(tmp_path / "a.md")])
    rows = [r for r in (tmp_path / "a.md").read_text().splitlines() if r.startswith("| ")]
    assert len(rows) == 2 + len(ablation.ROWS)  # header, rule, one per configuration
    assert rows[2].startswith("| pendulum_robust (all improvements) |")


def test_disturbance_recovery_is_measured_for_each_preset(tmp_path, capsys):
    from framework.tools import disturbance

    disturbance.main(["--seeds", "2", "--max-kick", "0.2", "--step", "0.1", "--horizon", "0.5",
                      "--presets", "paper_pendulum,pendulum_robust,lqr_pendulum",
                      "--out", str(tmp_path)])  # fmt: skip
    table = (tmp_path / "disturbance.md").read_text()
    assert "| paper_pendulum |" in table and "| pendulum_robust |" in table
    assert "| lqr_pendulum | 2/2 | 0.2 | 0.2 |" in table  # the LQR catches the whole grid
    assert (tmp_path / "disturbance.png").read_bytes()[:4] == b"\x89PNG"
    rows = (tmp_path / "disturbance.csv").read_text().splitlines()
    assert rows[0] == ("kick,paper_pendulum,paper_pendulum_all,pendulum_robust,pendulum_robust_all,"
                       "lqr_pendulum,lqr_pendulum_all") and len(rows) == 4  # fmt: skip


def test_a_push_at_the_hip_goes_through_the_contact_and_tips_the_lqrs_foot():
    """On leg_stand, pushes are horizontal impulses at a joint through the physics: the LQR
    recovers from 5 N·s at the hip and not from 40 N·s (its foot tips); a push without
    --push-at, or at a joint the robot does not have, is one line naming the option."""
    import numpy as np
    import pytest
    import torch

    from framework.config import compose_train_config
    from framework.control.lqr import lqr_controller
    from framework.control.rollout import closed_loop
    from framework.starts import equilibrium_state
    from framework.tools import disturbance
    from framework.tools.cli import UsageError
    from framework.trainer import build

    env, _ = build(compose_train_config(["robot=leg_stand", "learner=lqr", "log.progress=false"]))
    law = lqr_controller(env.robot, env.dt)
    ok = disturbance.fractions(env, lambda d: law, np.array([5.0, 40.0]), "impulse", 200, 1,
                               "leg_left_3_joint")  # fmt: skip
    assert ok[:, 0].tolist() == [True, False]
    p = disturbance.point_pushes(env.robot, "leg_left_3_joint", 40.0)
    q, v = equilibrium_state(env.robot)
    e = disturbance.evaluation_env(env, 1)
    shown = closed_loop(e, law, q[None], v[None], 60, push=(0, p[:1]), after_failure=20)
    assert shown.q[..., 2].abs().max() > env.robot.cfg.tip_bound  # the foot tipped
    with pytest.raises(UsageError, match="--push-at is needed for leg_stand"):
        disturbance.fractions(env, lambda d: law, np.array([5.0]), "impulse", 10, 1)
    with pytest.raises(UsageError, match="--push-at='trunk'; allowed: a joint, or JOINT:com"):
        disturbance.point_pushes(env.robot, "trunk", 5.0)
    assert torch.isfinite(p).all()


def test_a_zero_torque_policy_recovers_only_from_no_kick():
    import torch

    from framework.tools.disturbance import recovers
    from framework.trainer import build
    from tests.conftest import train_config

    env, _ = build(train_config("num_seeds=2"))

    def zero(obs):
        return torch.zeros(obs.shape[0], 1, dtype=torch.float64)

    assert recovers(env, zero, 0.0, 100).all()  # x = 0 upright is an equilibrium
    assert not recovers(env, zero, 0.5, 300).any()  # unstable: it falls


def test_an_impulse_push_changes_the_velocity_by_the_inverse_mass_matrix():
    import numpy as np
    import pinocchio as pin

    from framework.robot import make_robot
    from framework.starts import equilibrium_state
    from framework.tools.disturbance import push_velocities
    from tests.conftest import train_config

    robot = make_robot(train_config("experiment=leg_balance").robot)
    q, _ = equilibrium_state(robot)
    m = pin.crba(robot.model, robot.model.createData(), q.numpy())
    m = np.triu(m) + np.triu(m, 1).T
    dv = push_velocities(robot, 2.0, "impulse").numpy()
    assert dv.shape == (6, 3)
    np.testing.assert_allclose(m @ dv[:3].T, 2.0 * np.eye(3), atol=1e-9)  # M Δv = p, each joint
    np.testing.assert_allclose(dv[3:], -dv[:3])
    assert np.array_equal(push_velocities(robot, 2.0, "velocity").numpy()[:3], 2.0 * np.eye(3))


def test_members_of_k_robots_are_pushed_as_one_controller_each(tmp_path, capsys):
    from framework.tools import disturbance

    disturbance.main(["--seeds", "2", "--max-kick", "0.2", "--step", "0.1", "--horizon", "0.3",
                      "--presets", "pendulum_ppo", "--sim-time", "0.2",
                      "--out", str(tmp_path)])  # fmt: skip
    rows = (tmp_path / "disturbance.csv").read_text().splitlines()
    assert rows[0] == "kick,pendulum_ppo,pendulum_ppo_all" and len(rows) == 4
    assert all(float(r.split(",")[2]) in (0.0, 0.5, 1.0) for r in rows[1:])  # 2 members, not 32


def test_the_reference_row_is_the_robots_lqr(tmp_path, capsys):
    from framework.tools import disturbance

    disturbance.main(["--seeds", "2", "--max-kick", "0.2", "--step", "0.1", "--horizon", "0.5",
                      "--presets", "pendulum_robust", "--unit", "impulse", "--reference",
                      "--out", str(tmp_path)])  # fmt: skip
    table = (tmp_path / "disturbance.md").read_text()
    assert "--unit impulse --reference" in table and "(N·m·s)" in table
    assert "| LQR of pendulum (model) | 1/1 | 0.2 | 0.2 |" in table  # it catches the whole grid


def test_the_numpy_reference_is_pinrls_paper_run_written_plainly():
    """Fed member 0's own noise draws (NoiseTable: a generator seeded with the seed, chunks of
    1024 normal draws), the plain loop fails at exactly pinrl's failure steps."""
    import torch

    from framework.tools.bench_reference import paper_loop, reference_config
    from framework.trainer import train
    from tests.conftest import train_config

    for seed in (2, 3):
        result = train(train_config(f"seed={seed}", "sim_time=30", "log.members=0"))
        g = torch.Generator().manual_seed(seed)
        draws = torch.cat([torch.randn(1024, 1, generator=g, dtype=torch.float64)
                           for _ in range(3)])[:3000, 0].numpy()  # fmt: skip
        steps = paper_loop(reference_config(30.0), seed, noise=draws)
        assert len(steps) > 10 and steps == result.failure_steps[0]


def test_pushing_a_finished_run_measures_what_training_it_again_measures(tmp_path):
    """``--runs`` loads the run's checkpoint and its summary's success: its row equals the row
    of the same preset and seeds trained afresh (every fraction); a directory without a
    summary.json is one line naming --runs."""
    import numpy as np
    import pytest

    from framework.tools import disturbance
    from framework.tools.cli import UsageError
    from tests.framework.test_cli import run

    run_dir = tmp_path / "run"
    proc = run(tmp_path, "experiment=pendulum_mlp", "num_seeds=3", "sim_time=30",
               "log.progress=false", "log.figures=false", f"hydra.run.dir={run_dir}")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    kicks = np.array([0.0, 1.0, 2.0, 3.0])
    loaded, env = disturbance.measure_run(str(run_dir), kicks, 1.0)
    fresh = disturbance.measure("pendulum_mlp", 3, 0, kicks, 1.0, sim_time=30)
    assert loaded["learned"] == fresh["learned"] and loaded["seeds"] == 3
    np.testing.assert_array_equal(loaded["fractions_all"], fresh["fractions_all"])
    np.testing.assert_array_equal(loaded["fractions"], fresh["fractions"])
    assert loaded["fractions_all"][0] > loaded["fractions_all"][-1]  # 3 rad/s loses some
    assert env.robot.cfg.name == "pendulum"
    with pytest.raises(UsageError, match="--runs"):
        disturbance.measure_run(str(tmp_path), kicks, 1.0)

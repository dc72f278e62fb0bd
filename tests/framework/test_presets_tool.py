"""pinrl-presets: the learner × robot table beside the paper's learner."""

from __future__ import annotations

from framework.tools import presets


def test_the_learner_table_measures_every_preset_against_the_paper_learner(tmp_path, capsys):
    presets.main(["--presets", "lqr_pendulum,pendulum_ppo", "--seeds", "2", "--sim-time", "0.5",
                  "--out", str(tmp_path)])  # fmt: skip
    rows = [r for r in (tmp_path / "learners.md").read_text().splitlines() if r.startswith("| ")]
    assert len(rows) == 2 + 3  # header, rule, paper_pendulum added first, the two asked for
    cells = {r.split(" | ")[1].strip("`"): [c.strip() for c in r.split("|")] for r in rows[2:]}
    assert set(cells) == {"paper_pendulum", "lqr_pendulum", "pendulum_ppo"}
    assert cells["paper_pendulum"][-2] == "1.00"  # the wall-time unit
    assert cells["lqr_pendulum"][5] == "yes (LQR)" and cells["pendulum_ppo"][5] == "no"
    assert cells["pendulum_ppo"][4] == "16"  # K robots per seed
    assert cells["lqr_pendulum"][7] == "1.00"  # never fails: success 1, 0 env-steps to it
    assert cells["lqr_pendulum"][9] == "0"
    assert "Measured" in (tmp_path / "presets.md").read_text()


def test_a_swingup_preset_is_measured_against_the_energy_reference(tmp_path):
    presets.main(["--presets", "pendulum_swingup", "--seeds", "2", "--sim-time", "1",
                  "--out", str(tmp_path)])  # fmt: skip
    rows = [r for r in (tmp_path / "presets.md").read_text().splitlines() if r.startswith("| ")]
    swing = next(r for r in rows if r.startswith("| pendulum_swingup "))
    cells = [c.strip() for c in swing.split("|")]
    assert cells[5].endswith(" reference")  # basin_vs_reference
    assert float(cells[8].split(", ")[1]) > 0  # the reference's time to upright
    learners = (tmp_path / "learners.md").read_text().splitlines()
    assert "(reference)" in next(r for r in learners if "| `pendulum_swingup` |" in r)
    assert "(lqr)" in next(r for r in learners if "| `paper_pendulum` |" in r)

"""pinrl-soften: the cross-entropy fit of the softened LQR's g and c on the real closed loop."""

from __future__ import annotations

import json

import pytest

from framework.tools.soften import main

B3 = ("eval.low=[0,0,0,-0.09,-0.09,-0.09,0,0,0,-0.6,-0.6,-0.6]",
      "eval.high=[0,0,0,0.09,0.09,0.09,0,0,0,0.6,0.6,0.6]")  # fmt: skip


def test_the_fit_holds_more_fit_starts_than_the_lqr_on_a_foot_that_can_tip(tmp_path, capsys):
    """Three iterations of 8 draws on 48 starts of leg_stand's wide box: the LQR of the welded
    leg tips the foot from most of them; the best softened law found holds more."""
    path = tmp_path / "fit.json"
    argv = [
        "robot=leg_stand",
        "learner=lqr",
        *B3,
        "eval.seconds=3",
        "--starts",
        "48",
        "--population",
        "8",
        "--iterations",
        "3",
        "--seed",
        "5",
        "--json",
        str(path),
    ]
    assert main(argv) == 0
    fit = json.loads(path.read_text())
    assert fit["held"] > fit["held_lqr"] + 0.1, fit
    assert len(fit["gain_scale"]) == 3 and all(c > 0 for c in fit["correction_clip"])
    assert max(fit["history"]) == fit["held"] and len(fit["history"]) == 3
    assert "learner.gain_scale=[" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv,expected",
    [
        (["learner=sac"], "learner='sac' is invalid; allowed: lqr"),
        (["learner=lqr", "--seed", "0"], "--seed=0 is invalid; allowed: a seed other than eval"),
        (["learner=lqr", "learner.gain_scale=[0.5]"], "learner.gain_scale and learner.correcti"),
        (["learner=lqr", "--population", "1"], "--population=1 is invalid"),
    ],
)
def test_pinrl_soften_refuses_bad_input_in_one_line(argv, expected, tmp_path, capsys):
    path = tmp_path / "fit.json"
    assert main([*argv, "--json", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"pinrl-soften: error: {expected}") and err.count("\n") == 1
    assert not path.exists()

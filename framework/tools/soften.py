"""``pinrl-soften``: fit the softened LQR u = u_eq + clip(−diag(g) K δx, ±c) on the closed loop.

The configured robot's LQR (``learner=lqr``, its K unsoftened) is softened per actuator
(framework/control/softened.py). g and c are fitted by the cross-entropy method to hold the most
of ``--starts`` starts drawn uniformly from the config's evaluation box with ``--seed``, which
should not be the evaluation's ``eval.seed``: the fitted law is then measured on starts it was
not fitted on, e.g. by ``pinrl-train ... learner=lqr learner.gain_scale=G
learner.correction_clip=C``. Prints g, c and the fractions held; ``--json`` writes them.

    pinrl-soften robot=leg_stand learner=lqr 'eval.low=[…]' 'eval.high=[…]' --seed 777
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from framework.tools.cli import CommandParser, UsageError, positive_int, run_command

PROG = "pinrl-soften"


def main(argv: list[str] | None = None) -> int:
    """Console entry point of ``pinrl-soften``."""
    return run_command(PROG, lambda: _main(argv))


def _main(argv: list[str] | None) -> None:
    from framework.config import compose_train_config
    from framework.control.softened import fit_softened
    from framework.evaluation_starts import test_starts
    from framework.trainer import build

    p = CommandParser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument("overrides", nargs="*", help="Hydra overrides of conf/config.yaml")
    p.add_argument("--starts", type=positive_int, default=128, help="fit starts from the box")
    p.add_argument("--seed", type=int, default=777, help="seed of the fit starts (not eval.seed)")
    p.add_argument("--population", type=positive_int, default=16)
    p.add_argument("--iterations", type=positive_int, default=8)
    p.add_argument("--json", metavar="PATH", help="also write the fit as JSON")
    a = p.parse_args(argv)
    if a.population < 2:
        raise UsageError(f"--population={a.population} is invalid; allowed: an integer ≥ 2")
    cfg = compose_train_config(["log.progress=false", *a.overrides])
    if cfg.learner.name != "lqr":
        raise UsageError(f"learner={cfg.learner.name!r} is invalid; allowed: lqr (its gain is "
                         "the one softened)")  # fmt: skip
    if cfg.learner.gain_scale is not None or cfg.learner.correction_clip is not None:
        raise UsageError("learner.gain_scale and learner.correction_clip are invalid here; "
                         "allowed: null (they are what is fitted)")  # fmt: skip
    if a.seed == cfg.eval.seed:
        raise UsageError(
            f"--seed={a.seed} is invalid; allowed: a seed other than eval.seed="
            f"{cfg.eval.seed} (the law is measured on the evaluation's starts)"
        )
    cfg = dataclasses.replace(cfg, num_seeds=1)
    env, lqr = build(cfg)
    eval_cfg = dataclasses.replace(cfg.eval, seed=a.seed, samples=a.starts, starts="sample",
                                   kicks=[])  # fmt: skip
    starts = test_starts(eval_cfg, env.robot)
    box = starts.in_box
    fit = fit_softened(env, lqr, starts.q[box], starts.v[box], cfg.eval.seconds,
                       a.population, a.iterations, a.seed, log=print)  # fmt: skip
    g = ", ".join(f"{x:.3g}" for x in fit["gain_scale"])
    c = ", ".join(f"{x:.4g}" for x in fit["correction_clip"])
    print(
        f"gain_scale [{g}], correction_clip [{c}]: holds {fit['held']:.3f} of the "
        f"{fit['starts']} fit starts, the LQR {fit['held_lqr']:.3f}"
    )
    print(
        f"use: learner.gain_scale=[{g.replace(' ', '')}] "
        f"learner.correction_clip=[{c.replace(' ', '')}]"
    )
    if a.json:
        path = Path(a.json)
        try:
            path.write_text(json.dumps({**fit, "seed": a.seed}, indent=2) + "\n")
        except OSError as exc:
            raise UsageError(f"--json={a.json!r} cannot be written ({exc.strerror})") from exc
        print(f"-> {path}")

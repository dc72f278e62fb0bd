"""``pinrl-disturbance``: how hard a push the learned controllers recover from (the paper's claim).

Each preset is trained over ``--seeds`` seeds; the *learned* seeds are those with no failure
in the last half of the run. Their deterministic policies (no noise, no learning) are then
started upright, x = 0, with an initial-state kick ẋ₀ = ±k rad/s (an impulse of k·m l² N·m·s)
and run for ``--horizon`` s on the Pinocchio dynamics; a seed recovers from k if it does not
fail for either sign. Reported: the largest k that ≥ 95 % of the learned seeds recover from.
``lqr_pendulum`` (the model-based LQR, saturated at u_max) is the reference row: what the
torque bound allows a good linear controller.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from framework.config import compose_train_config
from framework.control.rollout import closed_loop
from framework.env import PinocchioEnv
from framework.outputs import atomic_write
from framework.trainer import train

PRESETS = ("paper_pendulum", "pendulum_robust", "pendulum_balance", "lqr_pendulum")


def recovers(env: PinocchioEnv, policy, kick: float, steps: int) -> torch.Tensor:
    """Bool [B]: member b, started at x = 0, ẋ = kick, does not fail within ``steps``."""
    q = torch.zeros_like(env.q_init)
    v = torch.full_like(env.v_init, kick)
    return closed_loop(env, policy, q, v, steps, reinit=False, record=False).held


def measure(preset: str, seeds: int, seed: int, kicks: np.ndarray, horizon: float) -> dict:
    """Train ``preset`` over ``seeds`` seeds, then the recovery fraction of its learned seeds."""
    cfg = compose_train_config(
        [f"experiment={preset}", f"num_seeds={seeds}", f"seed={seed}", "log.progress=false",
         "log.members=0", "log.figures=false", "checkpoint_every=0"]
    )  # fmt: skip
    r = train(cfg)
    learned = torch.tensor(r.success())
    env, steps = r.env, round(horizon / r.env.dt)
    fractions, all_seeds = [], []
    for k in kicks:
        ok = recovers(env, r.learner.policy, k, steps) & recovers(env, r.learner.policy, -k, steps)
        fractions.append(float(ok[learned].double().mean()) if learned.any() else float("nan"))
        all_seeds.append(float(ok.double().mean()))
    fr, fr_all = np.array(fractions), np.array(all_seeds)
    return {
        "preset": preset,
        "learned": int(learned.sum()),
        "seeds": seeds,
        "fractions": fr,
        "fractions_all": fr_all,
        "largest_kick": largest(kicks, fr),
        "largest_kick_all": largest(kicks, fr_all),
    }


def largest(kicks: np.ndarray, fractions: np.ndarray) -> float | None:
    """The largest k such that ≥ 95 % recover from every k' ≤ k (None: no seed to count)."""
    if np.isnan(fractions).all():
        return None
    bad = ~(fractions >= 0.95)
    first_fail = np.argmax(bad) if bad.any() else len(kicks)
    return float(kicks[first_fail - 1]) if first_fail > 0 else 0.0


def main(argv: list[str] | None = None) -> None:
    """Console entry point of ``pinrl-disturbance``: the table, and with ``--out`` its files."""
    p = argparse.ArgumentParser(prog="pinrl-disturbance", description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=100)
    p.add_argument("--seed", type=int, default=0, help="first seed")
    p.add_argument("--max-kick", type=float, default=3.0, help="largest kick tried, rad/s")
    p.add_argument("--step", type=float, default=0.05, help="kick grid step, rad/s")
    p.add_argument("--horizon", type=float, default=5.0, help="s to survive after the kick")
    p.add_argument("--presets", default=",".join(PRESETS))
    p.add_argument("--out", help="folder for disturbance.md and disturbance.png")
    a = p.parse_args(argv)
    kicks = np.round(np.arange(0.0, a.max_kick + 1e-9, a.step), 6)
    rows = [measure(pr, a.seeds, a.seed, kicks, a.horizon) for pr in a.presets.split(",")]
    lines = [
        f"`pinrl-disturbance --seeds {a.seeds} --seed {a.seed} --max-kick {a.max_kick:g} "
        f"--step {a.step:g} --horizon {a.horizon:g}`",
        "",
        "| preset | learned seeds | largest kick ẋ₀ that ≥ 95 % of learned seeds recover from "
        "(rad/s) | … of all seeds |",
        "| --- | ---: | ---: | ---: |",
    ]
    for r in rows:
        learned = "–" if r["largest_kick"] is None else f"{r['largest_kick']:g}"
        lines.append(f"| {r['preset']} | {r['learned']}/{r['seeds']} | {learned} | "
                     f"{r['largest_kick_all']:g} |")  # fmt: skip
    print("\n".join(lines))
    if not a.out:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "disturbance.md", lambda t: t.write_text("\n".join(lines) + "\n"))
    csv = ["kick," + ",".join(f"{r['preset']},{r['preset']}_all" for r in rows)]
    csv += [
        f"{k:g}," + ",".join(f"{r['fractions'][i]:.4g},{r['fractions_all'][i]:.4g}" for r in rows)
        for i, k in enumerate(kicks)
    ]
    atomic_write(out / "disturbance.csv", lambda t: t.write_text("\n".join(csv) + "\n"))
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for r in rows:
        if r["learned"]:
            ax.plot(kicks, r["fractions"], "o-", ms=3,
                    label=f"{r['preset']} ({r['learned']} learned)")  # fmt: skip
        else:
            ax.plot(kicks, r["fractions_all"], "s--", ms=3, label=f"{r['preset']} (all seeds)")
    ax.axhline(0.95, color="grey", ls=":", label="95 %")
    ax.set_xlabel("initial-state kick |ẋ₀| from upright (rad/s), both signs")
    ax.set_ylabel("fraction of seeds recovering")
    ax.set_title(f"deterministic learned policies, {a.horizon:g} s after the kick", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_write(out / "disturbance.png", lambda t: fig.savefig(t, dpi=110, format="png"))

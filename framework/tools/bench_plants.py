"""pinrl-bench's plant table: the env-step of robots on their own plants (``robot.randomize``)
against the same env on the model, timed in the same run.

Each robot is timed as :func:`framework.tools.bench.env_stepping` times it, with and without the
randomisation of ``leg_balance_robust`` (link masses ±30 %, one period of latency): on the
default sample of 16 plants that robots pick from at each start (rows of one plant step in one
ABA call), and with ``plants=null`` (a plant of its own per robot and start: one ABA call each).
"""

from __future__ import annotations

from collections.abc import Callable

RANDOMIZE = ["robot.randomize.mass=[0.7,1.3]", "robot.randomize.latency=0.01"]
"""The randomisation timed: leg_balance_robust's."""
TARGET = 1.5
"""The sampled plants' env-step at B ≥ 1024 costs at most this many times the model's."""


def plant_table(results: dict, robots: list[str], batch: int, steps: int, repeat: int,
                env_stepping: Callable[..., dict]) -> list[str]:  # fmt: skip
    """Time each robot at ``batch`` with ``env_stepping`` (pinrl-bench's) on the model, on the
    16 sampled plants and on a plant per robot; the results in ``results["plants"]``, the
    table's lines returned."""
    rows, out = [], {}
    for robot in robots:
        base = [] if robot == "pendulum" else [f"robot={robot}", "learner=ppo"]
        model = env_stepping(batch, steps, repeat, base)["pinrl_us"]
        sample = env_stepping(batch, steps, repeat, [*base, *RANDOMIZE])["pinrl_us"]
        per_robot = [*base, *RANDOMIZE, "robot.randomize.plants=null"]
        own = env_stepping(batch, steps, repeat, per_robot)["pinrl_us"]
        out[robot] = {"batch": batch, "model_us": model, "sampled_us": sample, "own_us": own}
        target = f"≤ {TARGET:g}×" if batch >= 1024 else "–"
        rows.append(f"| {robot} | {batch} | {model:.3f} | {sample:.3f} | {sample / model:.2f}× "
                    f"| {target} | {own:.3f} | {own / model:.2f}× |")  # fmt: skip
    results["plants"] = out
    return [
        "| randomised plants (mass ±30 %, 1 period late) | batch | model µs/env-step "
        "| 16 plants µs | ratio | target | a plant per robot µs | ratio |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
        *rows,
    ]

"""``pinrl-eval RUN``: the basin of a finished run's learned controllers, from chosen starts.

The run is rebuilt from its checkpoint (:func:`framework.tools.loaded_run.load_run`) and each
member's deterministic policy is evaluated as ``pinrl-train`` does after learning
(:mod:`framework.control.evaluation`), with the run's own ``eval`` settings unless options
replace them. Writes ``eval.json`` (the summary fields: basin, basin_lqr, basin_vs_lqr, kicks)
and ``basin.png`` into ``--out`` (default ``RUN/eval``); eval.json last, so a folder with it is
complete. A directory that is not a finished run gets one line and nothing is written.

``--perturb FIELD=VALUE …`` (the fields of ``eval.perturb``, framework/plant.py) also runs every
member and the nominal LQR on ``--plants`` perturbed test plants
(:mod:`framework.control.robustness`); ``--scales`` repeats that with the ranges' deviations
from the nominal model scaled (0: the model itself) and draws ``robustness.png``. eval.json's
``perturbed`` lists each scale's fields; the run's own ``eval.perturb`` is used without
``--perturb``.

``--oracle`` adds ``basin_oracle``: the cross-entropy method's corrections to the reference from
each box start, a bound from below on the fraction any controller holds
(:mod:`framework.control.oracle`; ``--oracle-population``, ``--oracle-iterations``); with test
plants also ``basin_perturbed_oracle``, the search on each of the first ``--oracle-plants``
plants (:func:`framework.control.robustness.perturbed_oracle`). ``--oracle-member M`` corrects
member M's policy instead of the reference: what the search adds to a learned controller.

``--strategy`` adds ``strategy.png`` (:mod:`framework.control.strategy_plot`): member
``--member``'s sensors and torques beside the LQR's from the first box start it holds and the
LQR loses, for ``--strategy-seconds``; eval.json's ``strategy_start`` is that start's offset.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path

from framework.control.basin_plot import basin_figure
from framework.control.evaluation import evaluate
from framework.control.robustness import perturbed_basin, scaled
from framework.control.robustness_plot import describe, robustness_figure, robustness_table
from framework.errors import ConfigError
from framework.evaluation_starts import EVAL_STARTS
from framework.outputs import atomic_write
from framework.plant import SCALES, TORQUES, PlantConfig
from framework.plant_dynamics import check_plant
from framework.tools.cli import CommandParser, UsageError, run_command
from framework.tools.loaded_run import check_member, load_run, member_policy

PROG = "pinrl-eval"
OPTIONS = {
    "seconds": "--seconds",
    "settle_fraction": "--settle-fraction",
    "starts": "--starts",
    "grid_points": "--grid-points",
    "samples": "--samples",
    "seed": "--seed",
    "low": "--low",
    "high": "--high",
    "kicks": "--kicks",
}
"""EvalConfig field → the option that sets it (errors name the option)."""


def parser() -> CommandParser:
    """The command line of pinrl-eval."""
    p = CommandParser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument("run_dir", type=Path, help="a run directory written by pinrl-train")
    p.add_argument("--seconds", type=float, help="hold time per start, s")
    p.add_argument(
        "--settle-fraction", type=float, help="settled: ends within this share of the box"
    )
    p.add_argument("--starts", help=f"one of: {', '.join(EVAL_STARTS)}")
    p.add_argument("--grid-points", type=int, help="grid points per state entry")
    p.add_argument("--samples", type=int, help="number of uniform draws over the box")
    p.add_argument("--seed", type=int, help="seed of the sample")
    p.add_argument("--low", type=float, nargs="+", help="box lower corner (δq, δv)")
    p.add_argument("--high", type=float, nargs="+", help="box upper corner (δq, δv)")
    p.add_argument("--kicks", type=float, nargs="*", help="velocity kicks ±k from equilibrium")
    p.add_argument("--no-lqr", action="store_true", help="skip the LQR reference")
    p.add_argument(
        "--oracle",
        action="store_true",
        help="also basin_oracle: CEM corrections to the reference from each start",
    )
    p.add_argument("--oracle-population", type=int, default=64, help="CEM draws per start")
    p.add_argument("--oracle-iterations", type=int, default=6, help="CEM iterations")
    p.add_argument("--oracle-member", type=int,
                   help="--oracle corrects member M's policy (default: the LQR)")  # fmt: skip
    p.add_argument("--oracle-plants", type=int,
                   help="--oracle on the first N test plants too (default: all)")  # fmt: skip
    add_perturb_arguments(p, "test plants' ranges, e.g. mass=0.7,1.3 latency=0.01 noise=0.01")
    p.add_argument(
        "--scales",
        type=float,
        nargs="+",
        help="evaluate the ranges scaled by each (0: nominal; default 1)",
    )
    p.add_argument("--out", type=Path, help="output folder (default: RUN/eval)")
    p.add_argument(
        "--strategy",
        action="store_true",
        help="also strategy.png: the member against the LQR from a start only it holds",
    )
    p.add_argument("--member", type=int, default=0, help="the member of --strategy (default 0)")
    p.add_argument("--strategy-seconds", type=float, default=1.0,
                   help="the horizon of --strategy, s (default 1)")  # fmt: skip
    return p


def add_perturb_arguments(p: CommandParser, what: str) -> None:
    """``--perturb FIELD=VALUE…`` (described by ``what``) and ``--plants N``: the mismatched
    plants of pinrl-eval and of pinrl-export's check."""
    p.add_argument("--perturb", nargs="+", metavar="FIELD=VALUE", help=what)
    p.add_argument("--plants", type=int, help="with --perturb: test plants (default 16)")


def perturb_config(base: PlantConfig, items: list[str] | None) -> PlantConfig:
    """``base`` with the ``--perturb`` FIELD=VALUE items set (raises UsageError)."""
    if not items:
        return base
    fields = {f.name: f for f in dataclasses.fields(PlantConfig)}
    given = {}
    for item in items:
        name, _, value = item.partition("=")
        if name not in fields or not value:
            raise UsageError(f"--perturb {item!r} is invalid; allowed: FIELD=VALUE with FIELD "
                             f"one of {', '.join(fields)}")  # fmt: skip
        try:
            if name == "links":
                given[name] = value.split(",")
            elif name in (*SCALES, *TORQUES):
                given[name] = [float(x) for x in value.split(",")]
            else:
                given[name] = float(value)
        except ValueError:
            raise UsageError(f"--perturb {item!r} is invalid; allowed: numbers (a range: "
                             f"LOW,HIGH)") from None  # fmt: skip
    return dataclasses.replace(base, **given)


def eval_config(run, args):
    """The run's EvalConfig with the options given on the command line (raises UsageError)."""
    given = {f: getattr(args, f) for f in OPTIONS if getattr(args, f) is not None}
    given["perturb"] = perturb_config(run.cfg.eval.perturb, args.perturb)
    if args.plants is not None:
        given["perturb"] = dataclasses.replace(given["perturb"], plants=args.plants)
    cfg = dataclasses.replace(run.cfg.eval, **given)
    try:
        cfg.validate()
        if cfg.perturb.active:
            check_plant(cfg.perturb, "eval.perturb", run.robot, run.env.dt)
    except ConfigError as exc:
        raise usage(exc) from exc
    return cfg


def main(argv: list[str] | None = None) -> int:
    """Console entry point of ``pinrl-eval``; returns the exit status (0, or 2 on bad input)."""
    return run_command(PROG, lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    args = parser().parse_args(argv)
    if not (args.run_dir / "summary.json").is_file():
        raise UsageError(
            f"{str(args.run_dir)!r} is not a finished run (no summary.json); allowed: a "
            "run directory that pinrl-train completed"
        )
    run = load_run(args.run_dir)
    cfg = eval_config(run, args)
    out = args.out or run.run_dir / "eval"
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out={str(out)!r} is a file; allowed: a directory")
    scales = perturb_scales(run, cfg, args.scales)
    for name, least in (("oracle_population", 2), ("oracle_iterations", 1),
                        ("oracle_plants", 1)):  # fmt: skip
        if getattr(args, name) is not None and getattr(args, name) < least:
            flag = "--" + name.replace("_", "-")
            raise UsageError(f"{flag}={getattr(args, name)} is invalid; allowed: an integer "
                             f"≥ {least}")  # fmt: skip
    if args.oracle_member is not None:
        if not args.oracle:
            raise UsageError("--oracle-member is invalid without --oracle; allowed: --oracle")
        check_member(run, args.oracle_member, "--oracle-member")
    if args.strategy:
        check_member(run, args.member)
        if not args.strategy_seconds > 0:
            raise UsageError(f"--strategy-seconds={args.strategy_seconds} is invalid; allowed: > 0")
        if args.no_lqr:
            raise UsageError("--no-lqr is invalid with --strategy; allowed: the LQR beside it")
    try:
        basin = evaluate(run.env, run.learner, cfg, lqr=not args.no_lqr)
    except NotImplementedError as exc:
        raise UsageError(str(exc)) from exc
    except ConfigError as exc:
        raise usage(exc) from exc
    oracle = None
    if args.oracle:  # what some controller holds: a bound from below on the feasible fraction
        from framework.control.oracle import OracleConfig, oracle_basin

        search = OracleConfig(population=args.oracle_population, iterations=args.oracle_iterations)
        around = None
        if args.oracle_member is not None:
            around = ("member", member_policy(run, args.oracle_member))
        oracle = oracle_basin(run.env, cfg, search, around=around)
        if cfg.perturb.active:  # and on the test plants, each searched on its own plant
            from framework.control.robustness import perturbed_oracle

            oracle.update(perturbed_oracle(run.env, cfg, search, args.oracle_plants, around))
    perturbed = []
    for scale in scales:  # the same members and the nominal LQR on mismatched plants
        scaled_cfg = dataclasses.replace(cfg, perturb=scaled(cfg.perturb, scale))
        summary = perturbed_basin(run.env, run.learner, scaled_cfg).summary()
        perturbed.append({"perturb_scale": scale, **summary})
    out.mkdir(parents=True, exist_ok=True)
    basin_figure(basin, run.robot.offset_names(), out / "basin.png")
    if len(scales) > 1:
        robustness_figure(perturbed, out / "robustness.png")
        table = robustness_table(perturbed, " ".join([PROG, *map(str, argv or sys.argv[1:])]))
        atomic_write(out / "robustness.md", lambda t: t.write_text(table))
    report = {"run": str(run.run_dir), "seeds": [run.seed_of(i) for i in range(len(basin.held))],
              **basin.summary()}  # fmt: skip
    if oracle is not None:
        report.update(oracle)
    if perturbed:
        report["perturbed"] = perturbed
        given = next((r for r in perturbed if r["perturb_scale"] == 1.0), {})
        report.update({k: v for k, v in given.items() if k != "perturb_scale"})
    if args.strategy:
        report["strategy_start"] = strategy(run, basin, args.member, args.strategy_seconds, out)
    atomic_write(out / "eval.json", lambda t: t.write_text(json.dumps(report, indent=2) + "\n"))
    ref = basin.reference
    vs, lqr = report.get(f"basin_vs_{ref}_median"), report[f"basin_{ref}"]
    print(
        f"{PROG}: {len(basin.held)} member(s) × {report['eval_starts']} starts, "
        f"{cfg.seconds:g} s: basin (median) {report['basin_median']:.2f}"
        + ("" if lqr is None else f", {'LQR' if ref == 'lqr' else ref} {lqr:.2f}")
        + ("" if vs is None else f", basin_vs_{ref} (median) {vs:.2f}")
        + f" → {out}/"
    )
    if oracle is not None:
        by = oracle["oracle_around"]
        alone = "LQR" if by == "lqr" else f"member {args.oracle_member}" if by == "member" else by
        print(f"{PROG}: the CEM oracle holds {oracle['basin_oracle']:.3f} of "
              f"{oracle['oracle_starts']} box starts ({alone} alone "
              f"{oracle[f'basin_oracle_{by}']:.3f})")  # fmt: skip
        if "basin_perturbed_oracle" in oracle:
            print(f"{PROG}: on {oracle['oracle_plants']} test plants it holds "
                  f"{oracle['basin_perturbed_oracle']:.3f} ({alone} alone "
                  f"{oracle[f'basin_perturbed_oracle_{by}']:.3f})")  # fmt: skip
    for r in perturbed:
        base = r.get(f"basin_perturbed_{ref}")
        print(f"{PROG}: perturbed × {r['perturb_scale']:g} ({describe(r['eval_perturb'])}): "
              f"basin_perturbed (median) {r['basin_perturbed_median']:.2f}"
              + ("" if base is None else f", {ref.upper()} {base:.2f}"))  # fmt: skip
    return 0


def usage(exc: ConfigError) -> UsageError:
    """A config error of the evaluation as the option that set the field."""
    name = exc.field.removeprefix("eval.")
    if name == "perturb.plants":
        option = "--plants"
    elif name.startswith("perturb."):
        option = f"--perturb {name.removeprefix('perturb.')}"
    else:
        option = OPTIONS.get(name, exc.field)
    return UsageError(f"{option}={exc.value!r} is invalid; allowed: {exc.allowed}")


def perturb_scales(run, cfg, scales: list[float] | None) -> list[float]:
    """The scales of the perturbed evaluation (none without ``eval.perturb``), each range
    checked at each scale before anything runs (raises UsageError)."""
    if scales is None:
        return [1.0] if cfg.perturb.active else []
    if not cfg.perturb.active:
        raise UsageError("--scales is invalid without --perturb; allowed: --perturb FIELD=VALUE")
    for s in scales:
        if not (math.isfinite(s) and s >= 0):
            raise UsageError(f"--scales {s!r} is invalid; allowed: finite numbers ≥ 0")
        try:
            check_plant(scaled(cfg.perturb, s), "eval.perturb", run.robot, run.env.dt)
        except ConfigError as exc:
            raise usage(exc) from exc
    return list(scales)


def strategy(run, basin, member: int, seconds: float, out: Path) -> list[float] | None:
    """Write ``out/strategy.png`` for ``member``; the offset of its start (None, and a line
    saying so, if the member holds no start the LQR loses)."""
    from framework.control.lqr import lqr_controller
    from framework.control.strategy_plot import strategy_figure, strategy_start, traces

    i = strategy_start(basin, member)
    if i is None:
        print(f"{PROG}: member {member} holds no start the LQR loses: no strategy.png")
        return None
    q0, v0, robot = basin.starts.q[i], basin.starts.v[i], run.robot
    runs = {f"member {member} (seed {run.seed_of(member)})":
            traces(run.env, member_policy(run, member), q0, v0, seconds),
            "LQR": traces(run.env, lqr_controller(robot, run.env.dt), q0, v0, seconds)}  # fmt: skip
    offset = [round(x, 6) for x in basin.starts.offset[i].tolist()]
    strategy_figure(
        runs,
        robot.sensor_names(),
        robot.action_names(),
        out / "strategy.png",
        f"from the start δx = {offset}: held by member {member}, lost by the LQR",
    )
    return offset


if __name__ == "__main__":
    sys.exit(main())

"""``pinrl-train``: the Hydra app. Bad input is refused before Hydra creates a run directory.

Every config (each value of each swept field, too) is composed and validated first;
a user mistake prints one line ``pinrl-train: error: <field>=<value> …; allowed: …`` and
exits with status 2, without a traceback (``debug=true`` shows it). A multirun whose jobs,
equal besides seed and num_seeds, would share member seeds (member i is seed + i) is refused.
"""

from __future__ import annotations

import dataclasses
import sys
import warnings
from pathlib import Path

import hydra
from hydra import compose, initialize_config_module
from hydra.core.hydra_config import HydraConfig
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException
from omegaconf import DictConfig
from omegaconf.errors import (
    OmegaConfBaseException,
)

from framework.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from framework.config import register_configs, to_train_config
from framework.errors import ConfigError
from framework.record import RecordError
from framework.registry import RegistryError
from framework.robot import RobotLoadError
from framework.rundir import RESUME_MAY_CHANGE, RunDirError, hold, resume_argv
from framework.tools.cli import UsageError, explain, report, run_command

PROG = "pinrl-train"


def _validate(overrides: list[str]) -> None:
    """Compose the config for ``overrides`` and validate it as a run would (raises UsageError)."""
    from framework.learner import EnvInfo  # noqa: F401  (registries load through config)

    try:
        with initialize_config_module(config_module="conf", version_base="1.3"):
            cfg = compose("config", overrides=overrides)
        tc = to_train_config(cfg)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the run itself warns
            from framework.control.horizon import check_horizon
            from framework.evaluation_starts import check_evaluation_size
            from framework.trainer import build

            env, _ = build(dataclasses.replace(tc, num_seeds=1))  # the robot, the learner
            if tc.eval.enabled:  # the evaluation's size with the run's own members, and its
                # horizon against the robot's time scale
                check_evaluation_size(tc.eval, env.robot, tc.num_seeds + 1)
                check_horizon(tc.eval.seconds, env.robot, env.dt)
    except (
        HydraException,
        OmegaConfBaseException,
        ConfigError,
        RegistryError,
        RobotLoadError,
    ) as exc:
        raise UsageError(explain(exc)) from exc


LAUNCHER_PLUGINS = {
    "local_parallel": "hydra_joblib_launcher", "joblib": "hydra_joblib_launcher",
    "slurm": "hydra_submitit_launcher", "submitit_local": "hydra_submitit_launcher",
    "submitit_slurm": "hydra_submitit_launcher",
}  # fmt: skip
"""hydra/launcher option → the Hydra plugin it needs (the ``launchers`` extra)."""


def check_launcher(argv: list[str]) -> None:
    """Refuse a launcher whose Hydra plugin is not installed, naming the extra (UsageError)."""
    import importlib.util

    for a in argv:
        if a.startswith("hydra/launcher="):
            plugin = LAUNCHER_PLUGINS.get(a.split("=", 1)[1])
            if plugin and importlib.util.find_spec(f"hydra_plugins.{plugin}") is None:
                raise UsageError(
                    f"{a} needs Hydra's {plugin.replace('_', '-')} plugin; allowed: pip install "
                    "'pinrl[launchers]'"
                )


def precheck(argv: list[str]) -> None:
    """Validate every config the command line describes (each sweep value on its own)."""
    if any(a in ("--help", "-h", "--hydra-help", "--info", "--cfg", "-c") for a in argv):
        return
    check_launcher(argv)
    args = [a for a in argv if not a.startswith("-")]
    try:
        parsed = OverridesParser.create().parse_overrides(args)
    except HydraException as exc:
        raise UsageError(explain(exc)) from exc
    parsed = [o for o in parsed if not o.key_or_group.startswith("hydra")]
    plain = [o.input_line for o in parsed if not o.is_sweep_override()]
    sweeps = [o for o in parsed if o.is_sweep_override()]
    if not sweeps:
        _validate(plain)
    for o in sweeps:
        for value in o.sweep_string_iterator():
            _validate([*plain, f"{o.get_key_element()}={value}"])
    check_member_overlap(parsed, plain, sweeps)


def _member_seeds_of(plain: list[str], jobs: list[tuple[tuple[str, str], ...]]) -> list[tuple]:
    """(seed, num_seeds) of each job, composing each distinct combination of the job's
    top-level and group overrides (a dotted field such as learner.gamma cannot change them)."""
    from framework.tools.sweep import MEMBER_KEYS

    found: dict[tuple, tuple[int, int]] = {}
    out = []
    try:
        with initialize_config_module(config_module="conf", version_base="1.3"):
            for job in jobs:
                shaping = tuple(kv for kv in job if "." not in kv[0] or kv[0] in MEMBER_KEYS)
                if shaping not in found:
                    cfg = compose("config", overrides=[*plain, *(f"{k}={v}" for k, v in shaping)])
                    found[shaping] = (int(cfg.seed), int(cfg.num_seeds))
                out.append(found[shaping])
    except (HydraException, OmegaConfBaseException) as exc:
        raise UsageError(explain(exc)) from exc
    return out


def check_member_overlap(parsed: list, plain: list[str], sweeps: list) -> None:
    """Refuse a multirun sweeping seed or num_seeds whose jobs (Hydra's cartesian product of the
    sweep values), equal in every other swept key, share member seeds (UsageError)."""
    import itertools

    from framework.tools.sweep import MEMBER_KEYS, overlapping_members, seed_ranges

    if not any(o.get_key_element() in MEMBER_KEYS for o in sweeps):
        return
    axes = [[(o.get_key_element(), str(v)) for v in o.sweep_string_iterator()] for o in sweeps]
    jobs = list(itertools.product(*axes))
    members = _member_seeds_of(plain, jobs)
    seeds = [range(seed, seed + n) for seed, n in members]
    keys = [tuple(kv for kv in job if kv[0] not in MEMBER_KEYS) for job in jobs]
    pairs = overlapping_members(list(zip(keys, seeds)))
    if not pairs:
        return
    i, j, shared = pairs[0]

    def name(k: int) -> str:
        swept = [f"{key}={v}" for key, v in keys[k]]
        return " ".join([*swept, f"seed={members[k][0]}", f"num_seeds={members[k][1]}"])

    given = [o.input_line for o in parsed if o.get_key_element() in MEMBER_KEYS]
    width = max(n for _, n in members)
    first = min(seed for seed, _ in members)
    count = max(2, len({seed for seed, _ in members}))
    example = ",".join(str(first + width * m) for m in range(count))
    raise UsageError(
        f"{' '.join(given)}: jobs {name(i)} and {name(j)} share member seeds "
        f"{seed_ranges(shared)} (a job's members are seed … seed+num_seeds−1); allowed: seeds "
        f"num_seeds apart, e.g. seed={example}"
    )


def lqr_trace(result):
    """The LQR's closed loop from the run's initial state, for the figures (None if the figures
    or ``log.lqr_reference`` are off, nothing is logged, or the learner is the LQR)."""
    cfg = result.cfg
    if not (cfg.log.figures and cfg.log.lqr_reference) or result.log.shape[1] == 0:
        return None
    if cfg.learner.name == "lqr":
        return None
    from framework.control.reference import lqr_reference

    return lqr_reference(result.env, result.log.shape[0])


def _run(cfg: DictConfig) -> dict:
    """The Hydra task: one run into Hydra's output directory."""
    from framework.control.evaluation import evaluate_run
    from framework.ecosystem.monitor import open_monitor
    from framework.outputs import write_run
    from framework.robot import make_robot
    from framework.trainer import train

    try:
        tc = to_train_config(cfg)
    except (ConfigError, RegistryError) as exc:
        _fail(exc, bool(cfg.get("debug", False)))
    hc = HydraConfig.get()
    run_dir = Path(hc.runtime.output_dir)
    meta = {
        "robot": tc.robot.name,
        "learner": tc.learner.name,
        "experiment": hc.runtime.choices.get("experiment"),
    }
    try:
        with hold(run_dir, resuming=tc.resume is not None):
            payload = None
            if tc.resume is not None:
                payload, path = load_checkpoint(Path(tc.resume))
                same_config(tc, payload, path)
                print(f"resuming {run_dir} from {path.name} at step {payload['step']}")
            monitor = open_monitor(tc, run_dir, make_robot(tc.robot).action_names())
            try:
                result = train(tc, resume=payload, monitor=monitor, record_dir=run_dir,
                               on_checkpoint=lambda p: save_checkpoint(run_dir, p))  # fmt: skip
                figures = run_dir / "figures" if tc.log.figures else None
                extra = evaluate_run(result, figures)
                summary = write_run(result, run_dir, meta, extra, lqr_trace(result))
            except BaseException:
                if monitor is not None:
                    monitor.close()  # what was sent so far stays readable
                raise
            if monitor is not None:
                monitor.finish(summary, figures)
    except (RunDirError, CheckpointError, RecordError) as exc:
        _fail(exc, tc.debug)
    label = meta["experiment"] or f"{meta['robot']}/{meta['learner']}"
    ref = summary.get("eval_reference", "lqr")
    basin = summary.get(f"basin_vs_{ref}_median")
    print(
        f"{label}: {tc.num_seeds} seed(s) × {tc.steps} steps in "
        f"{result.wall_time:.2f} s; success_rate {summary['success_rate']:.2f}; "
        f"failures (median) {summary['failures_median']:g}; "
        + ("" if basin is None else f"basin_vs_{ref} (median) {basin:.2f}; ")
        + f"→ {run_dir}"
    )
    if (
        meta["experiment"] in (None, "paper_pendulum")
        and (meta["robot"], meta["learner"]) == PAPER_RUN
    ):
        print(PAPER_NOTE)
    if missed := summary.get("contact_unconverged_total"):
        print(f"warning: {missed} contact solve(s) stopped short of robot.contact_tolerance "
              f"within robot.contact_iterations (summary.json: contact_unconverged)")  # fmt: skip
    return summary


PAPER_RUN = ("pendulum", "rbf_actor_critic")
PAPER_NOTE = (
    "note: this is the seed paper's protocol, run faithfully: one start, 120 s, and about 10 % "
    "of seeds stop failing (100 seeds: docs/results/paper_pendulum.md); basin_vs_lqr tests a "
    "wider box than it trains on. A preset that balances: pinrl-train experiment=pendulum_ppo"
)
"""Printed after the default run (the paper's experiment), so its 0.00s are read as they are."""


def same_config(tc, payload: dict, path: Path) -> None:
    """Refuse to resume a checkpoint whose config differs from the run's, besides the fields
    that may change on resume (:data:`framework.rundir.RESUME_MAY_CHANGE`)."""
    import dataclasses

    from omegaconf import OmegaConf

    def normal(cfg) -> dict:
        d = OmegaConf.to_container(OmegaConf.create(cfg) if isinstance(cfg, str) else cfg)
        d.pop("resume", None)
        for field in RESUME_MAY_CHANGE:
            *parents, name = field.split(".")
            node = d
            for p in parents:
                node = node.get(p, {})
            node.pop(name, None)
        return d

    now = normal(OmegaConf.structured(dataclasses.replace(tc, resume=None)))
    if normal(payload["config"]) != now:
        raise CheckpointError(f"{path}: was written by a run with a different config")


def _fail(exc: BaseException, debug: bool) -> None:
    """Exit with the one-line error of ``exc`` (re-raise it with ``debug=true``)."""
    if debug:
        raise exc.__cause__ if isinstance(exc, UsageError) and exc.__cause__ else exc
    sys.exit(report(PROG, exc))


hydra_app = hydra.main(version_base="1.3", config_path="pkg://conf", config_name="config")(_run)


def main() -> None:
    """Console entry point of ``pinrl-train``."""
    argv = sys.argv[1:]
    debug = any(a in ("debug=true", "debug=True") for a in argv)
    try:
        register_configs()  # loads the plugins: a name registered twice stops here
    except RegistryError as exc:
        _fail(exc, debug)
    if argv and argv[0] == "--help-fields":
        from framework.tools.fields import help_fields

        sys.exit(run_command(PROG, lambda: print(help_fields(argv[1:])), debug))
    try:
        argv = resume_argv(argv)
        precheck(argv)
    except RunDirError as exc:
        _fail(exc, debug)
    except UsageError as exc:
        _fail(exc, debug)
    sys.argv = [sys.argv[0], *argv]
    try:
        hydra_app()
    finally:
        from framework.tools.sweep import write_pending

        write_pending()  # a multirun stopped by a failed job still gets its sweep summary

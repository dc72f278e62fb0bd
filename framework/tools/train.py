"""``pinrl-train``: the Hydra app. Bad input is refused before Hydra creates a run directory.

Every config (each value of each swept field, too) is composed and validated first;
a user mistake prints one line ``pinrl-train: error: <field>=<value> …; allowed: …`` and
exits with status 2, without a traceback (``debug=true`` shows it).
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
from framework.registry import RegistryError
from framework.robot import RobotLoadError
from framework.rundir import RunDirError, hold, resume_argv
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
            from framework.trainer import build

            build(dataclasses.replace(tc, num_seeds=1))  # loads the robot, checks the learner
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
    from framework.monitor import open_monitor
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
                result = train(tc, resume=payload, monitor=monitor,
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
    except (RunDirError, CheckpointError) as exc:
        _fail(exc, tc.debug)
    label = meta["experiment"] or f"{meta['robot']}/{meta['learner']}"
    basin = summary.get("basin_vs_lqr_median")
    print(
        f"{label}: {tc.num_seeds} seed(s) × {tc.steps} steps in "
        f"{result.wall_time:.2f} s; success_rate {summary['success_rate']:.2f}; "
        f"failures (median) {summary['failures_median']:g}; "
        + ("" if basin is None else f"basin_vs_lqr (median) {basin:.2f}; ")
        + f"→ {run_dir}"
    )
    return summary


def same_config(tc, payload: dict, path: Path) -> None:
    """Refuse to resume a checkpoint whose config differs from the run's (log.* aside)."""
    import dataclasses

    from omegaconf import OmegaConf

    def normal(cfg) -> dict:
        d = OmegaConf.to_container(OmegaConf.create(cfg) if isinstance(cfg, str) else cfg)
        d.pop("log", None), d.pop("resume", None), d.pop("debug", None)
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

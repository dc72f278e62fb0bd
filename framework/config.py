"""Structured configs (dataclasses in Hydra's ConfigStore): typos and wrong types are refused.

Each registered robot and learner contributes its config dataclass as the schema
``<group>/<name>_schema``; the YAML files in ``conf/<group>/`` extend those schemas.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from framework.dynamics import INTEGRATORS
from framework.errors import ConfigError
from framework.evaluation_starts import EVAL_STARTS
from framework.learner import LEARNERS
from framework.plant import PlantConfig
from framework.pushes import PushConfig
from framework.robot import ROBOTS
from framework.starts import StartConfig


@dataclass
class EnvConfig:
    """How the robot is simulated."""

    dt: float = 0.01
    """Control period in s: the learner acts and learns once per period (the paper's 0.01 s)."""
    integrator: str = "rk4"
    """euler (semi-implicit) or rk4; MapleSim integrates continuously, RK4 is closest."""
    substeps: int = 1
    """Integrator steps per control period."""
    parallel_threshold: int = 64
    """From this batch size on, physics runs in pin.abaInParallel."""
    max_acceleration: float = 1e4
    """A mean |Δv|/dt above this (rad/s² or m/s²) over one period is a diverged transition."""


@dataclass
class LogConfig:
    """What the run writes besides summary.json."""

    members: int = 8
    """metrics.csv holds every step of batch members 0 … members−1."""
    figures: bool = True
    """Write the paper's figures 4–8 as PNG."""
    lqr_reference: bool = True
    """Draw the LQR closed loop from the same initial state in the state and control figures."""
    stats_every: int = 10
    """With num_seeds > 1: every this many steps, record the 10/50/90 % quantiles over members."""
    td_gram_every: int = 0
    """Every this many steps add ψψᵀ, ψ = φ(x) − γφ(x'), to each member's E[ψψᵀ] (0 = off).
    summary.json then has the matrix's condition number per member (linear critics only)."""
    progress: bool = True
    """Show a progress bar."""
    backend: str = "csv"
    """csv: metrics.csv and stats.csv only; tensorboard or wandb: also stream the learning
    signals, the config, the summary and the figures to TorchRL's logger of that name in the
    run directory (framework/ecosystem/monitor.py)."""
    scalars_every: int = 100
    """With backend tensorboard or wandb: send the scalars every this many control steps."""


@dataclass
class EvalConfig:
    """The evaluation after learning: each member's deterministic policy from test starts."""

    enabled: bool = True
    """Evaluate every run (basin in summary.json, figures/basin.png)."""
    seconds: float = 5.0
    """A start is held if the policy does not fail from it within this many s: at least 10
    control periods and 3 time scales of the robot (framework/control/horizon.py)."""
    settle_fraction: float = 0.1
    """A held start has settled if at the horizon's end each entry of its offset (δq, δv) from
    the equilibrium lies within this fraction of the test box's half-width (``basin_settled``;
    entries the box does not span are not tested)."""
    max_rollouts: int = 2_000_000
    """Refuse, before training, an evaluation of more closed loops than this: test starts ×
    (members + the LQR)."""
    starts: str = "auto"
    """grid (grid_points per state entry), sample (``samples`` uniform draws) or auto: a grid
    for a 1-joint robot, a sample otherwise."""
    grid_points: int = 11
    """Points per state entry of the grid over the box (11 × 11 = 121 for the pendulum); an
    entry whose low equals its high gets one."""
    samples: int = 256
    """Number of uniform draws over the box (starts=sample)."""
    seed: int = 0
    """Seed of the sample: every run and member is tested from the same starts."""
    low: list[float] | None = None
    """Lower corner of the box of offsets (δq, δv) from the equilibrium; null: the robot's."""
    high: list[float] | None = None
    """Upper corner; null: the robot's start box."""
    kicks: list[float] = field(default_factory=list)
    """Extra starts at the equilibrium with one joint's velocity kicked by ±k (rad/s or m/s)."""
    starts_per_member: int | None = None
    """Box starts each member is tested from (the kick starts always all). null: every one,
    unless that simulates more robot-steps than the run's loop did, and over 2^24 in all; then
    each member gets its own seeded sample of as many as fit the loop's robot-steps (≥ 16).
    summary.json: eval_starts_per_member."""
    perturb: PlantConfig = field(default_factory=PlantConfig)
    """Model errors of the test plants: each member's policy and the nominal LQR are also run
    on ``perturb.plants`` plants drawn from these ranges (summary.json: basin_perturbed,
    basin_perturbed_lqr, basin_perturbed_vs_lqr; framework/control/robustness.py)."""

    def validate(self) -> None:
        """Refuse values the evaluation cannot use (the box is checked against the robot)."""
        if not (isinstance(self.seconds, float | int) and math.isfinite(self.seconds)
                and self.seconds > 0):  # fmt: skip
            raise ConfigError("eval.seconds", self.seconds, "a finite number of seconds > 0")
        if self.starts not in EVAL_STARTS:
            raise ConfigError("eval.starts", self.starts, ", ".join(EVAL_STARTS))
        if not (math.isfinite(self.settle_fraction) and self.settle_fraction > 0):
            raise ConfigError("eval.settle_fraction", self.settle_fraction, "a finite number > 0")
        if self.max_rollouts < 1:
            raise ConfigError("eval.max_rollouts", self.max_rollouts, "an integer ≥ 1")
        if self.grid_points < 1:
            raise ConfigError("eval.grid_points", self.grid_points, "an integer ≥ 1")
        n = self.starts_per_member
        if n is not None and not (isinstance(n, int) and n >= 1):
            raise ConfigError("eval.starts_per_member", n, "null (auto) or an integer ≥ 1")
        if self.samples < 1:
            raise ConfigError("eval.samples", self.samples, "an integer ≥ 1")
        if not all(math.isfinite(k) and k > 0 for k in self.kicks):
            raise ConfigError("eval.kicks", list(self.kicks), "finite numbers > 0 (rad/s)")


@dataclass
class TrainConfig:
    """The whole experiment: robot, learner, env and run length."""

    robot: Any = MISSING
    learner: Any = MISSING
    env: EnvConfig = field(default_factory=EnvConfig)
    log: LogConfig = field(default_factory=LogConfig)
    starts: StartConfig = field(default_factory=StartConfig)
    pushes: PushConfig = field(default_factory=PushConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    seed: int = 0
    """Seed of batch member 0; member i uses seed + i."""
    num_seeds: int = 1
    """B: independent members (a learner's weights and its robots) run as one batch."""
    num_envs: int = 1
    """K: robots per member; a member's learner acts for its K robots and averages its update
    over their K transitions. The env steps B·K robots (row b·K + j: member b's robot j)."""
    sim_time: float = 120.0
    """Simulated seconds of online learning (the paper's 120 s)."""
    checkpoint_every: int = 1000
    """Write checkpoint.pt every this many control steps (0: only at the end)."""
    resume: str | None = None
    """A run directory to continue from its last good checkpoint (pinrl-train resume=DIR)."""
    debug: bool = False
    """Show full tracebacks for errors."""

    def validate(self) -> None:
        """Refuse values the run cannot use."""
        e = self.env
        if not (isinstance(e.dt, float | int) and math.isfinite(e.dt) and e.dt > 0):
            raise ConfigError("env.dt", e.dt, "a finite number of seconds > 0")
        if e.integrator not in INTEGRATORS:
            raise ConfigError("env.integrator", e.integrator, ", ".join(INTEGRATORS))
        if e.substeps < 1:
            raise ConfigError("env.substeps", e.substeps, "an integer ≥ 1")
        if not (math.isfinite(self.sim_time) and self.sim_time > 0):
            raise ConfigError("sim_time", self.sim_time, "a finite number of seconds > 0")
        if round(self.sim_time / e.dt) < 1:
            raise ConfigError("sim_time", self.sim_time, f"at least one control period ({e.dt} s)")
        if not (math.isfinite(e.max_acceleration) and e.max_acceleration > 0):
            raise ConfigError("env.max_acceleration", e.max_acceleration, "a finite number > 0")
        if self.checkpoint_every < 0:
            raise ConfigError("checkpoint_every", self.checkpoint_every, "an integer ≥ 0")
        if self.num_seeds < 1:
            raise ConfigError("num_seeds", self.num_seeds, "an integer ≥ 1")
        if self.num_envs < 1:
            raise ConfigError("num_envs", self.num_envs, "an integer ≥ 1")
        if self.log.members < 0:
            raise ConfigError("log.members", self.log.members, "an integer ≥ 0")
        if self.log.td_gram_every < 0:
            raise ConfigError("log.td_gram_every", self.log.td_gram_every, "an integer ≥ 0")
        if self.log.stats_every < 1:
            raise ConfigError("log.stats_every", self.log.stats_every, "an integer ≥ 1")
        if self.log.scalars_every < 1:
            raise ConfigError("log.scalars_every", self.log.scalars_every, "an integer ≥ 1")
        check_backend(self.log.backend)
        self.starts.validate()
        self.pushes.validate()
        self.eval.validate()

    @property
    def steps(self) -> int:
        """Number of control steps, sim_time / dt."""
        return round(self.sim_time / self.env.dt)


BACKENDS = {"csv": None, "tensorboard": "tensorboard", "wandb": "wandb"}
"""log.backend → the package it needs (and pinrl's extra of that name;
framework/ecosystem/monitor.py)."""


def check_backend(backend: str) -> None:
    """Refuse an unknown backend, or one whose package does not import, in one line."""
    if backend not in BACKENDS:
        raise ConfigError("log.backend", backend, ", ".join(BACKENDS))
    package = BACKENDS[backend]
    if package is None:
        return
    try:
        importlib.import_module(package)
    except ImportError:
        allowed = f"csv, or install it: pip install 'pinrl[{package}]'"
        raise ConfigError("log.backend", backend, allowed) from None


def run_name(experiment: str | None, robot: str, learner: str) -> str:
    """Folder name of a run under outputs/: the experiment, or robot-learner without one."""
    return experiment if experiment and experiment != "None" else f"{robot}-{learner}"


OmegaConf.register_new_resolver("pinrl_run_name", run_name, replace=True)

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
"""pinrl's Hydra config folder (the ``conf`` package)."""


def register_configs() -> None:
    """Put the top-level schema and every plugin's config schema into Hydra's ConfigStore.

    A plugin's schema is the top-level config ``schema_<group>_<name>``, outside every group so
    that ``--help`` does not list it as a choice; ``conf/<group>/<name>.yaml`` extends it with
    ``defaults: [/schema_<group>_<name>@_here_]``. A plugin with no such file (a third-party
    one, found through its entry point) is stored as ``<group>/<name>`` itself: its dataclass
    defaults are its config, so ``robot=<name>`` selects it with no file in this repo.
    """
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=TrainConfig)
    for group, registry in (("robot", ROBOTS), ("learner", LEARNERS)):
        for name in registry.names():
            schema = registry.get(name).config_class
            cs.store(name=f"schema_{group}_{name}", node=schema)
            if not (CONF_DIR / group / f"{name}.yaml").is_file():
                cs.store(group=group, name=name, node=schema)


def _refuse_unknown_keys(node: DictConfig, prefix: str = "") -> None:
    """Keys added with ``+key=…`` that the node's dataclass does not declare are errors."""
    typ = OmegaConf.get_type(node)
    allowed = {f.name for f in dataclasses.fields(typ)} if dataclasses.is_dataclass(typ) else None
    for key in node.keys():
        path = f"{prefix}{key}"
        if allowed is not None and key not in allowed:
            where = prefix.rstrip(".") or "the top level"
            raise ConfigError(
                path, node[key], f"a known key of {where}: {', '.join(sorted(allowed))}"
            )
        child = node._get_node(key)
        if isinstance(child, DictConfig) and not child._is_missing() and not child._is_none():
            _refuse_unknown_keys(child, f"{path}.")


def to_train_config(cfg: DictConfig) -> TrainConfig:
    """The composed DictConfig as typed dataclasses, validated (raises ConfigError)."""
    _refuse_unknown_keys(cfg)
    for group, registry in (("robot", ROBOTS), ("learner", LEARNERS)):
        name = cfg[group].get("name")
        if name not in registry.names():
            raise ConfigError(f"{group}.name", name, ", ".join(registry.names()))
    tc: TrainConfig = OmegaConf.to_object(cfg)
    tc.validate()
    return tc


def compose_train_config(overrides: list[str] | tuple[str, ...] = ()) -> TrainConfig:
    """The validated TrainConfig of ``conf/config.yaml`` with ``overrides`` (no Hydra app)."""
    from hydra import compose, initialize_config_module

    register_configs()
    with initialize_config_module(config_module="conf", version_base="1.3"):
        cfg = compose("config", overrides=list(overrides))
    return to_train_config(cfg)

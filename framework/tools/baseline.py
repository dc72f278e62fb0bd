"""``pinrl-baseline sb3``: Stable-Baselines3's PPO or SAC on a pinrl task, scored as pinrl's own.

``pinrl-baseline sb3 [--algo ppo|sac] [--seeds N] [--seed S] [--out DIR] [--sb3 KEY=VALUE …]
[overrides …]`` composes the same config as ``pinrl-train`` with the same overrides (e.g.
``experiment=pendulum_ppo``) and trains SB3 on that task, one seed after another:

- the robot, its fields, ``env.*`` and ``starts.mode`` go to
  :class:`framework.ecosystem.sb3.PinocchioVecEnv`
  (``num_envs`` robots per seed in one batched env, as pinrl's members have);
- the budget is pinrl's: ``sim_time / dt`` control steps of every one of the ``num_envs``
  robots (SB3 finishes its last rollout, so it may take up to one rollout more: reported);
  an episode ends at a failure, or at the task's time limit (a swing-up's), as in pinrl's
  training;
- SB3's own defaults (``MlpPolicy``, ``device=cpu``), the seed as SB3's ``seed``, and the
  ``--sb3`` hyperparameters (Python literals, e.g. ``--sb3 gamma=0.98``).

Then each seed's deterministic policy is evaluated by pinrl's evaluation (the same test starts
and LQR reference as ``pinrl-train``'s), and ``DIR/summary.json`` gets the fields of
``pinrl-train``'s summary that apply (success by the same rule, failures, basin, wall), with
the models in ``DIR/models/seed_<s>.zip``. Default DIR:
``outputs/baseline/sb3_<algo>/<experiment>``.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib.util
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from framework.config import TrainConfig, compose_train_config
from framework.control.evaluation import evaluate_controllers
from framework.outputs import SUCCESS_RULE, atomic_write, quantiles
from framework.run_result import succeeded
from framework.tools.cli import CommandParser, UsageError, positive_int, run_command

PROG = "pinrl-baseline"
ALGOS = ("ppo", "sac")


def robot_kwargs(cfg: TrainConfig) -> dict:
    """The ``make`` kwargs of :mod:`framework.ecosystem.gym` that describe ``cfg``'s robot and
    env."""
    if cfg.pushes.rate > 0:
        raise UsageError("pushes.rate > 0 is not in the Gymnasium env; allowed: pushes.rate=0")
    s = cfg.starts
    if s.low is not None or s.high is not None or s.std is not None:
        raise UsageError("starts.low/high/std are not in the Gymnasium env; allowed: null")
    fields = {f.name: getattr(cfg.robot, f.name) for f in dataclasses.fields(cfg.robot)}
    fields.pop("name")
    e = cfg.env
    return {**fields, "dt": e.dt, "integrator": e.integrator, "substeps": e.substeps,
            "starts": s.mode}  # fmt: skip


def hyperparameters(pairs: list[str]) -> dict:
    """``KEY=VALUE`` pairs as a dict of Python literals (UsageError naming a bad one)."""
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.isidentifier():
            raise UsageError(f"--sb3={pair!r} is invalid; allowed: KEY=VALUE")
        try:
            out[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            out[key] = value  # a bare word: a string (e.g. activation names)
    return out


def action_offset(cfg: TrainConfig, offset: str) -> tuple[np.ndarray | None, list | None]:
    """(u₀, r) of ``--action-offset``: none, or the equilibrium's holding torques u_eq and the
    preset's ``learner.u_max`` (else the effort limit): pinrl's ``action_offset=equilibrium``."""
    if offset == "none":
        return None, None
    from framework.control.linearize import equilibrium
    from framework.robot import make_robot

    u_eq = np.asarray(equilibrium(make_robot(cfg.robot)).tau, dtype=np.float64)
    return u_eq, getattr(cfg.learner, "u_max", None)


def train_seed(algo: str, cfg: TrainConfig, seed: int, extra: dict, model_path: Path,
               offset: tuple = (None, None)) -> dict:  # fmt: skip
    """Train SB3's ``algo`` on ``cfg``'s task with ``seed``; its failures, timings and policy.
    ``offset``: (u₀, r) of :func:`action_offset` (u = a·u_max without)."""
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.logger import Logger

    from framework.ecosystem.sb3 import PinocchioVecEnv

    vec = PinocchioVecEnv(cfg.robot.name, cfg.num_envs, action_offset=offset[0],
                          action_range=offset[1], **robot_kwargs(cfg))  # fmt: skip
    vec.seed(seed)
    cls = {"ppo": PPO, "sac": SAC}[algo]
    try:
        model = cls("MlpPolicy", vec, seed=seed, device="cpu", verbose=0, **extra)
    except TypeError as exc:
        raise UsageError(f"--sb3: {exc}; allowed: {cls.__name__}'s keyword arguments") from None
    model.set_logger(Logger(None, []))  # SB3's default makes an empty /tmp/SB3-<date> folder
    t0 = time.perf_counter()
    model.learn(total_timesteps=cfg.steps * cfg.num_envs)
    wall = time.perf_counter() - t0
    model_path.parent.mkdir(parents=True, exist_ok=True)
    model.save(model_path)

    def controller(obs: torch.Tensor) -> torch.Tensor:
        """The deterministic policy's torque u = a·u_max at obs [S, d]."""
        action, _ = model.predict(obs.numpy(), deterministic=True)
        return vec.policy_torque(action)

    return {
        **outcome(vec.failure_steps, vec.step_count, cfg.env.dt),
        "wall_time": wall,
        "controller": controller,
        "env": vec.sim,
        "hyperparameters": _hyperparameters(model),
    }


def outcome(failure_steps: list[list[int]], steps: int, dt: float) -> dict:
    """A member's steps, failures, last failure time and success (pinrl-train's rule,
    :func:`framework.trainer.succeeded`) from its robots' failure steps."""
    failures = [s for env in failure_steps for s in env]
    last = max(failures) if failures else None
    return {
        "steps": steps,
        "failures": len(failures),
        "last_failure_time": None if last is None else round((last + 1) * dt, 9),
        "success": succeeded(last, steps),
    }


def _hyperparameters(model) -> dict:
    """The model's scalar hyperparameters (as SB3 set them)."""
    names = ("learning_rate", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda",
             "clip_range", "ent_coef", "vf_coef", "buffer_size", "tau", "train_freq")  # fmt: skip
    out = {}
    for name in names:
        value = getattr(model, name, None)
        if value is None:
            continue
        out[name] = value if isinstance(value, int | float | str) else repr(value)
    return out


def run(algo: str, cfg: TrainConfig, extra: dict, out: Path, experiment: str | None,
        offset: str = "none") -> dict:  # fmt: skip
    """Every seed of ``cfg``, then the evaluation; returns the summary (written to ``out``)."""
    import stable_baselines3

    seeds = [cfg.seed + i for i in range(cfg.num_seeds)]
    models = out / "models"
    centre = action_offset(cfg, offset)  # once: building a robot can take a second (Talos)
    runs = [train_seed(algo, cfg, s, extra, models / f"seed_{s}.zip", centre) for s in seeds]
    env = runs[0]["env"]
    extra_fields = {}
    if cfg.eval.enabled:
        basin = evaluate_controllers(env, [r["controller"] for r in runs], cfg.eval)
        extra_fields = basin.summary()
    success = [r["success"] for r in runs]
    failures = [r["failures"] for r in runs]
    wall = sum(r["wall_time"] for r in runs)
    steps = runs[0]["steps"]
    return {
        "robot": cfg.robot.name,
        "learner": f"sb3_{algo}",
        "experiment": experiment,
        "seed": cfg.seed,
        "num_seeds": cfg.num_seeds,
        "num_envs": cfg.num_envs,
        "seeds": seeds,
        "sim_time": cfg.sim_time,
        "sim_time_taken": steps * cfg.env.dt,
        "dt": cfg.env.dt,
        "steps": steps,
        "failures": failures,
        "last_failure_time": [r["last_failure_time"] for r in runs],
        "success": success,
        "success_rate": sum(success) / len(success),
        "success_rule": SUCCESS_RULE.replace("learner.explore_until", "never (SB3 samples)"),
        **quantiles(failures, "failures"),
        **extra_fields,
        "wall_time": wall,
        "wall_time_per_seed": [r["wall_time"] for r in runs],
        "env_steps_per_second": steps * cfg.num_envs * len(runs) / wall,
        "action_offset": offset,
        "sb3_version": stable_baselines3.__version__,
        "sb3_hyperparameters": runs[0]["hyperparameters"],
    }


def vs_key(summary: dict) -> str:
    """The summary's basin ratio: ``basin_vs_lqr``, or ``basin_vs_reference`` on a swing-up."""
    return f"basin_vs_{summary.get('eval_reference') or 'lqr'}"


def report(summary: dict, command: str) -> str:
    """baseline.md: the dated command and the run's row (success, basin, wall)."""
    import datetime

    key = vs_key(summary)
    vs = summary.get(key) or []
    median = f"{float(np.median(vs)):.2f}" if vs else "–"
    n = summary["num_seeds"]
    return (
        f"# {summary['learner']} on {summary['experiment'] or summary['robot']}\n\n"
        f"Measured {datetime.date.today().isoformat()} with SB3 {summary['sb3_version']}:\n\n"
        f"```bash\n{command}\n```\n\n"
        "| robot | task (preset) | learner | K robots per seed | simulated s | seeds | success "
        f"| median {key} | wall s (all seeds) |\n| --- | --- | --- | ---: | ---: | --- "
        "| ---: | ---: | ---: |\n"
        f"| {summary['robot']} | {summary['experiment']} | {summary['learner']} | "
        f"{summary['num_envs']} | {summary['sim_time_taken']:g} | {summary['seeds'][0]}–"
        f"{summary['seeds'][-1]} | {summary['success_rate']:.2f} | {median} | "
        f"{summary['wall_time']:.0f} |\n\n"
        f"{n} seeds, one after another; actions around "
        f"{'the holding torques' if summary.get('action_offset') == 'equilibrium' else 'u = 0'}"
        f"; SB3's hyperparameters: {summary['sb3_hyperparameters']}.\n"
    )


def parser() -> CommandParser:
    """The command line of pinrl-baseline."""
    p = CommandParser(prog=PROG, description="Train Stable-Baselines3 on a pinrl task.")
    p.add_argument("library", choices=["sb3"], help="the library (sb3: Stable-Baselines3)")
    p.add_argument("--algo", choices=ALGOS, default="ppo", help="SB3 algorithm (default ppo)")
    p.add_argument("--seeds", type=positive_int, default=None, help="seeds (default: config's)")
    p.add_argument("--seed", type=int, default=None, help="first seed (default: config's)")
    p.add_argument("--out", type=Path, default=None, help="output directory")
    p.add_argument("--action-offset", choices=("none", "equilibrium"), default="none",
                   help="u = a·u_max (none) or u_eq + a·u_max (equilibrium: the holding "
                   "torques, as pinrl's learner.action_offset)")  # fmt: skip
    p.add_argument("--sb3", action="append", default=[], metavar="KEY=VALUE",
                   help="an SB3 hyperparameter (repeatable), e.g. gamma=0.98")  # fmt: skip
    p.add_argument("overrides", nargs="*", help="pinrl-train overrides, e.g. experiment=…")
    return p


def main(argv: list[str] | None = None) -> int:
    """Console entry point of ``pinrl-baseline``; returns the exit status (0, or 2)."""
    return run_command(PROG, lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    args = parser().parse_intermixed_args(argv)
    if importlib.util.find_spec("stable_baselines3") is None:
        raise UsageError("stable-baselines3 is missing; allowed: pip install 'pinrl[sb3]'")
    overrides = list(args.overrides)
    if args.seeds is not None:
        overrides.append(f"num_seeds={args.seeds}")
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    cfg = compose_train_config(overrides)
    robot_kwargs(cfg)  # refuses what the Gymnasium env does not have, before any training
    extra = hyperparameters(args.sb3)
    experiment = next((o.split("=", 1)[1] for o in args.overrides
                       if o.startswith("experiment=")), None)  # fmt: skip
    out = args.out or Path("outputs/baseline") / f"sb3_{args.algo}" / (experiment or "run")
    if (out / "summary.json").exists():
        raise UsageError(f"--out={str(out)!r} already holds a summary.json; allowed: a new one")
    summary = run(args.algo, cfg, extra, out, experiment, args.action_offset)
    command = " ".join(["pinrl-baseline", *(argv if argv is not None else sys.argv[1:])])
    atomic_write(out / "baseline.md", lambda tmp: tmp.write_text(report(summary, command)))
    atomic_write(out / "summary.json",
                 lambda tmp: tmp.write_text(json.dumps(summary, indent=2) + "\n"))  # fmt: skip
    key = vs_key(summary)
    basin = summary.get(key)
    median = "–" if not basin else f"{float(np.median(basin)):.2f}"
    print(f"{PROG}: sb3 {args.algo} on {cfg.robot.name}, {cfg.num_seeds} seed(s): success "
          f"{summary['success_rate']:.2f}, median {key} {median}, wall "
          f"{summary['wall_time']:.1f} s → {out / 'summary.json'}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())

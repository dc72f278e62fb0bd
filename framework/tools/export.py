"""``pinrl-export``: a trained controller as dependency-free C99, TorchScript or ONNX.

``pinrl-export <run dir> --format c|torchscript|onnx [--out DIR] [--member i]`` rebuilds the
run from its checkpoint.pt and writes member i's deterministic torque (no noise, clipped
to the effort limit) in the chosen format. The controller comes from the learner's own
:meth:`~framework.learner.Learner.export_policy`, so any learner that has one is exported:

- ``c``: ``pinrl_policy.h`` + ``pinrl_policy.c`` with weights, centres and sizes embedded as
  ``%.17g`` literals (doubles round-trip exactly); only ``<math.h>`` is needed.
- ``torchscript``: ``policy.pt`` (``torch.jit.load``), float64 obs [N, d] → torque [N, nu].
- ``onnx``: ``policy.onnx`` (float64), needs the ``onnx`` package.

The policy is a :class:`~framework.learner.ExportedPolicy`: C needs its own ``c_sources``,
TorchScript and ONNX only the module.

``--check`` (C only) compiles the export and runs it alone in the closed loop beside the torch
policy, on the model and, with ``--perturb FIELD=VALUE …`` or the run's ``eval.perturb``, on
perturbed plants (:mod:`framework.tools.export_check`); it writes ``check.json``.

Every file is written under a temporary name and renamed when all are complete; bad input
prints one line ``pinrl-export: error: …`` and exits with status 2, writing nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import sys
import warnings
from pathlib import Path

import torch
from torch import nn

from framework.atomic import atomic_write, commit
from framework.control.c_source import ExportInfo
from framework.errors import ConfigError
from framework.learner import ExportedPolicy
from framework.robot import Robot
from framework.tools.cli import CommandParser, UsageError, run_command
from framework.tools.evaluate import add_perturb_arguments
from framework.tools.loaded_run import (
    LoadedRun,
    check_member,
    joint_units,
    load_run,
    torque_limit,
)

PROG = "pinrl-export"
FORMATS = ("c", "torchscript", "onnx")
OUTPUTS = {
    "c": ("pinrl_policy.h", "pinrl_policy.c"),
    "torchscript": ("policy.pt",),
    "onnx": ("policy.onnx",),
}


def export_info(run: LoadedRun, member: int) -> ExportInfo:
    """Provenance and the meaning of obs and torque for the exported files."""
    robot = run.robot
    q_u, v_u, t_u = joint_units(robot.model)
    commands = robot.command_names()  # a task's commands follow (q, v) in the observation
    obs_is_q_v = type(robot).observation is Robot.observation and not commands
    names = robot.state_names() + commands
    return ExportInfo(
        run_dir=str(run.run_dir),
        checkpoint_sha256=run.checkpoint_sha256,
        robot=run.cfg.robot.name,
        learner=run.cfg.learner.name,
        seed=run.seed_of(member),
        member=member,
        num_seeds=run.cfg.num_seeds,
        dt=run.env.dt,
        obs_names=names,
        obs_units=(
            q_u + v_u
            if type(robot).observation is Robot.observation
            else ["see the robot plugin"] * (len(names) - len(commands))
        )
        + ["see the robot plugin"] * len(commands),
        action_names=robot.action_names(),
        action_units=[t_u[i] for i in robot.actuated_dofs.tolist()],
        obs_is_q_v=obs_is_q_v,
        effort_limit=run.env.tau_max.tolist(),
    )


# --- TorchScript and ONNX -------------------------------------------------------------------
def example_obs(policy: ExportedPolicy, run: LoadedRun) -> torch.Tensor:
    """The states the export is checked at: the policy's ``example_obs()``, or by default the
    run's re-initial state and 8 fixed points around it."""
    x = policy.example_obs()
    if x is not None:
        return x
    x0 = run.learner.env_info.reinit_observation[:1].to(torch.float64)
    offsets = torch.linspace(-0.2, 0.2, 8, dtype=torch.float64).unsqueeze(1)
    return torch.cat((x0, x0 + offsets * torch.ones_like(x0)))


def member_export_policy(run: LoadedRun, member: int) -> ExportedPolicy:
    """The learner's ``export_policy`` of member ``member``; UsageError if it has none."""
    learner = run.learner
    try:
        policy = learner.export_policy(member, torque_limit(run))
    except NotImplementedError as exc:
        raise UsageError(f"{exc}; allowed: a learner that defines export_policy") from None
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    if not isinstance(policy, ExportedPolicy):  # a plugin's bug: keep the traceback
        what = f"learner {learner.cfg.name!r}'s export_policy returned {type(policy).__name__}"
        raise TypeError(f"{what}, not a framework.learner.ExportedPolicy")
    return policy


def c_form(policy: ExportedPolicy, run: LoadedRun, member: int) -> dict[str, str]:
    """The policy's ``c_sources``; UsageError if it has no C form (the default)."""
    try:
        return policy.c_sources(export_info(run, member))
    except NotImplementedError:
        name, allowed = run.cfg.learner.name, "--format torchscript, onnx"
        raise UsageError(f"learner {name!r}'s policy has no C form; allowed: {allowed}") from None


def write_torchscript(policy: nn.Module, path: Path, x: torch.Tensor) -> None:
    """Script ``policy`` and save it to ``path``; reload and compare before returning."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # torch.jit is deprecated in 2.13
        scripted = torch.jit.script(policy)
        scripted.save(str(path))
        loaded = torch.jit.load(str(path))
    if not torch.allclose(loaded(x), policy(x), rtol=0, atol=1e-12):
        raise RuntimeError("the reloaded TorchScript policy differs from the torch policy")


def onnx_missing() -> str | None:
    """Why ONNX export cannot run here, or None."""
    try:
        import onnx  # noqa: F401
    except ImportError:
        return "--format=onnx needs the onnx package; allowed: pip install 'pinrl[onnx]'"
    return None


def write_onnx(policy: nn.Module, path: Path, x: torch.Tensor) -> None:
    """Export ``policy`` (float64, dynamic batch) to ONNX; check with onnxruntime if installed."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript-based exporter is deprecated in 2.13
        torch.onnx.export(
            policy,
            (x,),
            str(path),
            dynamo=False,
            input_names=["obs"],
            output_names=["torque"],
            dynamic_axes={"obs": {0: "batch"}, "torque": {0: "batch"}},
            opset_version=17,
        )
    import onnx

    onnx.checker.check_model(onnx.load(str(path)))
    try:
        import onnxruntime as ort
    except ImportError:
        return
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = torch.from_numpy(session.run(None, {"obs": x.numpy()})[0])
    if not torch.allclose(got, policy(x), rtol=0, atol=1e-9):
        raise RuntimeError("onnxruntime's result differs from the torch policy")


# --- the command ----------------------------------------------------------------------------
def default_out(run_dir: Path, member: int) -> Path:
    """``<run dir>/export`` for member 0, ``<run dir>/export_member<i>`` for the others."""
    return run_dir / ("export" if member == 0 else f"export_member{member}")


def export(run: LoadedRun, fmt: str, out: Path, member: int = 0) -> list[Path]:
    """Write member ``member``'s policy of ``run`` in format ``fmt`` into ``out``; the paths."""
    policy = member_export_policy(run, member)
    sources = c_form(policy, run, member) if fmt == "c" else {}
    x = example_obs(policy, run)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    tmp = {name: out / f".{name}.tmp" for name in OUTPUTS[fmt]}
    try:
        if fmt == "c":
            for name, text in sources.items():
                tmp[name].write_text(text, encoding="ascii")
        elif fmt == "torchscript":
            write_torchscript(policy, tmp["policy.pt"], x)
        else:
            write_onnx(policy, tmp["policy.onnx"], x)
        return commit({out / name: path for name, path in tmp.items()})
    finally:
        for path in tmp.values():
            path.unlink(missing_ok=True)
        if created and not any(out.iterdir()):
            out.rmdir()  # a failed export leaves no empty directory behind


def parser() -> argparse.ArgumentParser:
    """The command line of pinrl-export."""
    p = CommandParser(
        prog=PROG, description="Export a trained controller as C99, TorchScript or ONNX."
    )
    p.add_argument("run_dir", type=Path, help="a run directory written by pinrl-train")
    p.add_argument("--format", required=True, help=f"one of: {', '.join(FORMATS)}")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output directory (default: <run dir>/export, or export_member<i>)",
    )
    p.add_argument("--member", type=int, default=0, help="batch member to export (default 0)")
    p.add_argument(
        "--check",
        action="store_true",
        help="compile the C and run it in the closed loop beside the torch policy",
    )
    add_perturb_arguments(p, "with --check: also on perturbed plants (pinrl-eval's --perturb)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Console entry point of ``pinrl-export``; returns the exit status (0, or 2 on bad input)."""
    return run_command(PROG, lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    args = parser().parse_args(argv)
    if args.format not in FORMATS:
        raise UsageError(f"--format={args.format!r} is unknown; allowed: {', '.join(FORMATS)}")
    if args.format == "onnx" and (why := onnx_missing()):
        raise UsageError(why)
    run = load_run(args.run_dir)
    member = check_member(run, args.member)
    out = args.out or default_out(run.run_dir, member)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out={str(out)!r} is a file; allowed: a directory")
    perturb = check_options(run, args)
    paths = export(run, args.format, out, member)
    names = ", ".join(p.name for p in paths)
    print(
        f"{PROG}: {run.cfg.robot.name} seed {run.seed_of(member)} (member {member}) "
        f"as {args.format} → {out}/ ({names})"
    )
    if args.check:
        from framework.tools.export_check import check

        report = check(run, member, out, perturb)
        atomic_write(out / "check.json", lambda t: t.write_text(json.dumps(report, indent=2)))
        line = (
            f"{PROG}: the C alone holds {report['basin_c']:.3f} of the box (torch policy "
            f"{report['basin_torch']:.3f}; the same starts: {report['same_starts_held']})"
        )
        if "basin_perturbed_c" in report:
            line += (
                f"; on perturbed plants {report['basin_perturbed_c']:.3f} (torch "
                f"{report['basin_perturbed_torch']:.3f}, nominal LQR "
                f"{report['basin_perturbed_lqr']:.3f})"
            )
        print(line)
    return 0


def check_options(run: LoadedRun, args):
    """The perturbation of ``--check`` (None: the run's ``eval.perturb``), its options checked
    before anything is written (raises UsageError)."""
    if not args.check:
        if args.perturb or args.plants is not None:
            raise UsageError("--perturb and --plants are invalid without --check; allowed: "
                             "--check --perturb FIELD=VALUE")  # fmt: skip
        return None
    if args.format != "c":
        raise UsageError(f"--check is invalid with --format={args.format}; allowed: --format c")
    if shutil.which("cc") is None:
        raise UsageError("--check needs a C compiler (cc) on PATH; allowed: one installed")
    from framework.plant_dynamics import check_plant
    from framework.tools.evaluate import perturb_config, usage

    perturb = perturb_config(run.cfg.eval.perturb, args.perturb)
    if args.plants is not None:
        perturb = dataclasses.replace(perturb, plants=args.plants)
    try:
        check_plant(perturb, "eval.perturb", run.robot, run.env.dt)
    except ConfigError as exc:
        raise usage(exc) from exc
    return perturb


if __name__ == "__main__":
    sys.exit(main())

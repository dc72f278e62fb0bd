"""``pinrl-export``: a trained controller as dependency-free C99, TorchScript or ONNX.

``pinrl-export <run dir> --format c|torchscript|onnx [--out DIR] [--member i]`` rebuilds the
run from its checkpoint.pt and writes member i's deterministic torque (no noise, clipped
to ±u_max and to the effort limit) in the chosen format, for ``rbf_actor_critic`` (here) and
``mlp_actor_critic`` (:mod:`framework.tools.export_mlp`):

- ``c``: ``pinrl_policy.h`` + ``pinrl_policy.c`` with weights, centres and sizes embedded as
  ``%.17g`` literals (doubles round-trip exactly); only ``<math.h>`` is needed.
- ``torchscript``: ``policy.pt`` (``torch.jit.load``), float64 obs [N, d] → torque [N, nu].
- ``onnx``: ``policy.onnx`` (float64), needs the ``onnx`` package.

Every file is written under a temporary name and renamed when all are complete; bad input
prints one line ``pinrl-export: error: …`` and exits with status 2, writing nothing.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Callable
from pathlib import Path

import torch
from torch import nn

from framework.atomic import commit
from framework.robot import Robot
from framework.tools.c_source import ExportInfo, c_double, c_header, c_rows
from framework.tools.loaded_run import (
    LoadedRun,
    RunArgumentParser,
    RunError,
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


class RBFPolicy(nn.Module):
    """u = clip(u_max·tanh(φ(x)ᵀw_a), ±τ_max), φ_k = a_k/Σa_l, a_k = exp(−‖s ⊙ (x − c_k)‖²).

    The dense form of the learner's features (any set of centres), with the largest
    exponent subtracted before exp (a softmax), like the learner's own features.
    """

    def __init__(self, centres, size, actor_weight, u_max: float, limit):
        super().__init__()
        f64 = torch.float64
        self.register_buffer("centres", torch.as_tensor(centres, dtype=f64).clone())  # [K, d]
        self.register_buffer("size", torch.as_tensor(size, dtype=f64).clone())  # [d]
        self.register_buffer("actor_weight", torch.as_tensor(actor_weight, dtype=f64).clone())
        self.register_buffer("limit", torch.as_tensor(limit, dtype=f64).clone())  # [nu]
        self.u_max = float(u_max)

    def example_obs(self) -> torch.Tensor:
        """A few observations around the basis, for tracing and the export-time check."""
        c = self.centres
        return torch.cat((c[:: max(1, len(c) // 7)], c.mean(0, keepdim=True) + 0.123))

    def c_sources(self, info: ExportInfo) -> dict[str, str]:
        """``pinrl_policy.h`` and ``pinrl_policy.c`` (see :func:`c_sources`)."""
        return c_sources(self, info)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Torque [N, nu] for obs [N, d] (float64)."""
        z = -((obs.unsqueeze(-2) - self.centres) * self.size).square().sum(-1)  # log a_k
        phi = torch.softmax(z, dim=-1)
        u = self.u_max * torch.tanh(phi @ self.actor_weight)  # eq. 11 without noise
        return torch.maximum(torch.minimum(u, self.limit), -self.limit)


def rbf_actor_critic_policy(run: LoadedRun, member: int) -> RBFPolicy:
    """Member ``member``'s deterministic actor of an ``rbf_actor_critic`` learner."""
    learner = run.learner
    feats = learner.features
    u_max = learner.cfg.u_max
    limit = torch.clamp(torque_limit(run), max=u_max)
    return RBFPolicy(feats.centres, feats.size, learner.actor_weight[member], u_max, limit)


def _mlp_policy(run: LoadedRun, member: int) -> nn.Module:
    from framework.tools.export_mlp import mlp_actor_critic_policy

    return mlp_actor_critic_policy(run, member)


def _ppo_policy(run: LoadedRun, member: int) -> nn.Module:
    from framework.tools.export_mlp import ppo_policy

    return ppo_policy(run, member)


EXPORTERS: dict[str, Callable[[LoadedRun, int], nn.Module]] = {
    "rbf_actor_critic": rbf_actor_critic_policy,
    "mlp_actor_critic": _mlp_policy,
    "ppo": _ppo_policy,
}
"""Learner name → the policy module of one member: an ``nn.Module`` (obs [N, d] → torque
[N, nu]) with ``example_obs()`` and ``c_sources(info)``."""


def export_info(run: LoadedRun, member: int) -> ExportInfo:
    """Provenance and the meaning of obs and torque for the exported files."""
    robot = run.robot
    q_u, v_u, t_u = joint_units(robot.model)
    obs_is_q_v = type(robot).observation is Robot.observation
    names = robot.state_names()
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
        obs_units=q_u + v_u if obs_is_q_v else ["see the robot plugin"] * len(names),
        action_names=robot.action_names(),
        action_units=t_u,
        obs_is_q_v=obs_is_q_v,
        effort_limit=run.env.tau_max.tolist(),
    )


def c_sources(policy: RBFPolicy, info: ExportInfo) -> dict[str, str]:
    """``pinrl_policy.h`` and ``pinrl_policy.c`` (ASCII, C99, only ``<math.h>``)."""
    k, d = policy.centres.shape
    nu = policy.actor_weight.shape[1]
    scalar = nu == 1
    doc = (
        " *   u = clip(u_max * tanh(sum_k phi_k(x) * w_k), -limit, limit),\n"
        " *   phi_k = a_k / sum_l a_l,  a_k = exp(-sum_d (s_d * (x_d - c_kd))^2),\n"
        f" * with u_max = {c_double(policy.u_max)}, limit = min(u_max, the robot's effort limit).\n"
        f" * Basis: {k} normalized Gaussian RBFs over {d} dimensions."
    )
    header, signature = c_header(
        info, d, nu, policy.limit.tolist(), doc, f"#define PINRL_NUM_FEATURES {k}\n"
    )
    centres = policy.centres.tolist()
    weights = policy.actor_weight.tolist()
    limits = ", ".join(c_double(x) for x in policy.limit.tolist())
    sizes = ", ".join(c_double(x) for x in policy.size.tolist())
    if scalar:
        out = "return clip(u_max * tanh(pre[0]), limit[0]);"
    else:
        out = (
            "for (j = 0; j < PINRL_ACTION_DIM; ++j) {\n"
            "        torque[j] = clip(u_max * tanh(pre[j]), limit[j]);\n    }"
        )
    source = f"""\
/* pinrl_policy.c -- generated by pinrl-export from
 *   {info.run_dir} (seed {info.seed}, member {info.member}); do not edit.
 * Build: cc -std=c99 -O2 -c pinrl_policy.c, link with -lm. See pinrl_policy.h.
 */
#include <math.h>

#include "pinrl_policy.h"

/* centre c_k of each basis function, row k = feature k */
static const double centres[PINRL_NUM_FEATURES][PINRL_OBS_DIM] = {{
{c_rows(centres)}
}};

/* size s_d per observation dimension */
static const double size[PINRL_OBS_DIM] = {{{sizes}}};

/* actor weights w_k, row k = feature k */
static const double weight[PINRL_NUM_FEATURES][PINRL_ACTION_DIM] = {{
{c_rows(weights)}
}};

static const double u_max = {c_double(policy.u_max)};
static const double limit[PINRL_ACTION_DIM] = {{{limits}}};

/* log a_k = -sum_d (s_d (x_d - c_kd))^2 */
static double log_activation(const double *obs, int k)
{{
    double z = 0.0;
    int d;
    for (d = 0; d < PINRL_OBS_DIM; ++d) {{
        double t = size[d] * (obs[d] - centres[k][d]);
        z -= t * t;
    }}
    return z;
}}

static double clip(double u, double bound)
{{
    return u > bound ? bound : (u < -bound ? -bound : u);
}}

{signature}
{{
    double pre[PINRL_ACTION_DIM];
    double z_max, total = 0.0;
    int j, k;
    /* phi_k = exp(z_k - z_max) / sum_l exp(z_l - z_max): no underflow to 0/0 */
    z_max = log_activation(obs, 0);
    for (k = 1; k < PINRL_NUM_FEATURES; ++k) {{
        double z = log_activation(obs, k);
        if (z > z_max) {{
            z_max = z;
        }}
    }}
    for (j = 0; j < PINRL_ACTION_DIM; ++j) {{
        pre[j] = 0.0;
    }}
    for (k = 0; k < PINRL_NUM_FEATURES; ++k) {{
        double a = exp(log_activation(obs, k) - z_max);
        total += a;
        for (j = 0; j < PINRL_ACTION_DIM; ++j) {{
            pre[j] += a * weight[k][j];
        }}
    }}
    for (j = 0; j < PINRL_ACTION_DIM; ++j) {{
        pre[j] /= total;
    }}
    {out}
}}
"""
    return {"pinrl_policy.h": header, "pinrl_policy.c": source}


# --- TorchScript and ONNX -------------------------------------------------------------------
def write_torchscript(policy: RBFPolicy, path: Path) -> None:
    """Script ``policy`` and save it to ``path``; reload and compare before returning."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # torch.jit is deprecated in 2.13
        scripted = torch.jit.script(policy)
        scripted.save(str(path))
        loaded = torch.jit.load(str(path))
    x = policy.example_obs()
    if not torch.allclose(loaded(x), policy(x), rtol=0, atol=1e-12):
        raise RuntimeError("the reloaded TorchScript policy differs from the torch policy")


def onnx_missing() -> str | None:
    """Why ONNX export cannot run here, or None."""
    try:
        import onnx  # noqa: F401
    except ImportError:
        return "--format=onnx needs the onnx package (pip install onnx onnxruntime)"
    return None


def write_onnx(policy: RBFPolicy, path: Path) -> None:
    """Export ``policy`` (float64, dynamic batch) to ONNX; check with onnxruntime if installed."""
    x = policy.example_obs()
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
    policy = EXPORTERS[run.cfg.learner.name](run, member)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    tmp = {name: out / f".{name}.tmp" for name in OUTPUTS[fmt]}
    try:
        if fmt == "c":
            for name, text in policy.c_sources(export_info(run, member)).items():
                tmp[name].write_text(text, encoding="ascii")
        elif fmt == "torchscript":
            write_torchscript(policy, tmp["policy.pt"])
        else:
            write_onnx(policy, tmp["policy.onnx"])
        return commit({out / name: path for name, path in tmp.items()})
    finally:
        for path in tmp.values():
            path.unlink(missing_ok=True)
        if created and not any(out.iterdir()):
            out.rmdir()  # a failed export leaves no empty directory behind


def parser() -> argparse.ArgumentParser:
    """The command line of pinrl-export."""
    p = RunArgumentParser(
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
    return p


def main(argv: list[str] | None = None) -> int:
    """Console entry point of ``pinrl-export``; returns the exit status (0, or 2 on bad input)."""
    try:
        args = parser().parse_args(argv)
        if args.format not in FORMATS:
            raise RunError(f"--format={args.format!r} is unknown; allowed: {', '.join(FORMATS)}")
        if args.format == "onnx" and (why := onnx_missing()):
            raise RunError(why)
        run = load_run(args.run_dir)
        name = run.cfg.learner.name
        if name not in EXPORTERS:
            raise RunError(f"learner {name!r} has no exporter; allowed: {', '.join(EXPORTERS)}")
        if name == "rbf_actor_critic" and run.cfg.learner.action_offset == "lqr":
            raise RunError(
                "learner.action_offset='lqr' of rbf_actor_critic (a residual on the LQR) is not "
                "exported yet; allowed: its runs with action_offset none, or residual "
                "mlp_actor_critic and ppo runs"
            )
        member = check_member(run, args.member)
        out = args.out or default_out(run.run_dir, member)
        if out.exists() and not out.is_dir():
            raise RunError(f"--out={str(out)!r} is a file; allowed: a directory")
        paths = export(run, args.format, out, member)
    except RunError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    names = ", ".join(p.name for p in paths)
    print(
        f"{PROG}: {run.cfg.robot.name} seed {run.seed_of(member)} (member {member}) "
        f"as {args.format} → {out}/ ({names})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

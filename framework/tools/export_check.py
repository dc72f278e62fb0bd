"""``pinrl-export --check``: the exported C controller, compiled and alone in the closed loop.

The C files just written are compiled with the system's C compiler (``cc``, strict C99) into a
shared library and called through ``ctypes``, one state at a time, as a real controller is.
From every test start of the run's evaluation
(:func:`framework.evaluation_starts.test_starts`) it runs beside the learner's own torch
policy, on the nominal model and, with ``--perturb`` (or the run's ``eval.perturb``), on the
perturbed test plants next to the nominal model's LQR
(:mod:`framework.control.robustness`). ``check.json`` records the fractions held, whether the
C controller holds exactly the starts the torch policy holds on the model, and whether it holds
as many on each perturbed plant.
"""

from __future__ import annotations

import ctypes
import dataclasses
import shutil
import subprocess
import tempfile
from pathlib import Path

import torch

from framework.control.closed_loops import held_from
from framework.control.horizon import check_horizon
from framework.control.robustness import perturbed_controllers
from framework.control.rollout import Controller
from framework.evaluation_starts import test_starts
from framework.tools.cli import UsageError
from framework.tools.loaded_run import LoadedRun, member_policy

C_FLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic"]
"""How the exported C is compiled: strict C99, every warning an error."""


def compiled_policy(src_dir: Path, obs_dim: int, nu: int) -> Controller:
    """The controller of ``src_dir/pinrl_policy.c``, compiled as a shared library: obs [N, d] →
    u [N, nu], one C call per row (raises UsageError without a C compiler or if it fails)."""
    cc = shutil.which("cc")
    if cc is None:
        raise UsageError("--check needs a C compiler (cc) on PATH; allowed: one installed")
    with tempfile.TemporaryDirectory(prefix="pinrl_check_") as lib_dir:  # removed once loaded
        lib_path = Path(lib_dir) / "libpinrl_policy.so"
        proc = subprocess.run([cc, *C_FLAGS, "-shared", "-fPIC", "-o", str(lib_path),
                               str(src_dir / "pinrl_policy.c"), "-lm"], capture_output=True,
                              text=True, timeout=120)  # fmt: skip
        if proc.returncode != 0:
            first = (proc.stderr.strip().splitlines() or ["no message"])[0]
            raise UsageError(f"--check: cc could not compile pinrl_policy.c ({first})")
        lib = ctypes.CDLL(str(lib_path))  # mapped: it stays loaded after its file is gone
    lib.pinrl_policy.argtypes = [ctypes.POINTER(ctypes.c_double)] + (
        [ctypes.POINTER(ctypes.c_double)] if nu > 1 else [])  # fmt: skip
    lib.pinrl_policy.restype = ctypes.c_double if nu == 1 else None
    row_type, out_type = ctypes.c_double * obs_dim, ctypes.c_double * nu

    def policy(obs: torch.Tensor) -> torch.Tensor:
        """The C call on each row."""
        rows = torch.as_tensor(obs).reshape(-1, obs_dim).tolist()
        if nu == 1:
            return torch.tensor([[lib.pinrl_policy(row_type(*r))] for r in rows],
                                dtype=torch.float64)  # fmt: skip
        out = []
        for r in rows:
            u = out_type()
            lib.pinrl_policy(row_type(*r), u)
            out.append(list(u))
        return torch.tensor(out, dtype=torch.float64).reshape(-1, nu)

    return policy


def check(run: LoadedRun, member: int, out: Path, perturb=None) -> dict:
    """The closed-loop check of the C in ``out`` (module doc): the fields of check.json."""
    env, cfg = run.env, run.cfg.eval
    if perturb is not None:
        cfg = dataclasses.replace(cfg, perturb=perturb)
    c = compiled_policy(out, env.obs_dim, env.nu)
    torch_policy = member_policy(run, member)
    starts = test_starts(cfg, env.robot)
    seconds = check_horizon(cfg.seconds, env.robot, env.dt) * env.dt
    held_c, held_t = held_from(env, [(c, 1), (torch_policy, 1)], starts, seconds)
    box = starts.in_box
    report = {
        "member": member, "eval_seconds": seconds, "eval_starts": int(box.sum()),
        "basin_c": held_c[0, box].double().mean().item(),
        "basin_torch": held_t[0, box].double().mean().item(),
        "same_starts_held": bool(torch.equal(held_c, held_t)),
    }  # fmt: skip
    if cfg.perturb.active:
        test = perturbed_controllers(env, [c, torch_policy], cfg)
        summary = test.summary()
        report |= {
            "eval_perturb": summary["eval_perturb"],
            "basin_perturbed_c": summary["basin_perturbed"][0],
            "basin_perturbed_torch": summary["basin_perturbed"][1],
            "basin_perturbed_lqr": summary.get("basin_perturbed_lqr"),
            "same_fraction_held_per_plant": bool(torch.equal(test.held[:, 0], test.held[:, 1])),
        }
    return report

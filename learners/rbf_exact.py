"""The torch kernel's step in C, bit for bit, used where it is proven so: ``kernel: torch``.

At B = 1 the torch kernel's ~40 small ops cost ~1.5 µs of dispatch each, several times their
arithmetic. ``learners/_rbf_exact.c`` does the same operations, each with the rounding ATen's
CPU kernel gives it: the fused multiply-adds of addcmul and of add with alpha, the sequential
small bmm, the cascade order of ``sum(-1)``, and exp and tanh by MKL's own functions, which
torch's library exports. Same operations, same bits; only the dispatch is gone.

Those roundings belong to this torch build on this CPU, so :func:`replica` proves them before
it hands the passes out: two learners of the same config, one on torch's operations and one on
the C passes, start from the same random weights and take the same few steps (random states,
rewards and failures, a re-initialisation, a non-finite row); every key the trainer reads and
every weight must agree bit for bit. Where they do not, or where the C is not built, or the
config takes a path the C does not replicate (K robots per member, a bmm above ATen's
small-size threshold), the torch operations run, as before. Every switch of
``_robust_steps`` is replicated (normalized η, traces, the tanh gradient).
``RBFActorCritic.runs_in`` says which passes run.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math
from pathlib import Path

import torch
from tensordict import TensorDict

from learners import rbf_fused, rbf_fused_kernels
from learners.features import NUMPY_ROWS

SMALL_BMM = 400
"""ATen's bmm adds in order, unfused, below this many multiply-adds per product (K·nu)."""
PROBE_STEPS = 4
LANES = (4, 8, 2)
"""Vector widths of torch's CPU sum to try, the likeliest first (4 on AVX2 and AVX-512 here)."""


def mkl_functions() -> tuple[int, int] | None:
    """The addresses of vmdExp and vmdTanh in torch's CPU library (what its exp and tanh call
    for float64), or None where this torch build has no MKL."""
    path = Path(torch.__file__).parent / "lib" / "libtorch_cpu.so"
    try:
        lib = ctypes.CDLL(str(path))
        return tuple(ctypes.cast(getattr(lib, f), ctypes.c_void_p).value
                     for f in ("vmdExp", "vmdTanh"))  # fmt: skip
    except (OSError, AttributeError):
        return None


def replicable(learner) -> bool:
    """Whether the C passes cover this learner's config (the proof is :func:`replica`'s)."""
    cfg, k = learner.cfg, learner.features.num_features
    return (
        cfg.kernel == "torch"
        and learner.num_envs == 1
        and k * learner.actor_weight.shape[-1] < SMALL_BMM
        and rbf_fused_kernels.available("exact")
    )


def replica(learner, env) -> rbf_fused.FusedKernel | None:
    """The C passes for ``learner`` (an RBFActorCritic on ``env``), if they cover its config
    and give its torch operations' bits on this machine; None otherwise."""
    mkl = mkl_functions()
    if mkl is None or not replicable(learner):
        return None
    try:
        lanes = next((w for w in LANES if _probe(type(learner), learner.cfg, env, mkl, w)), None)
    except ImportError:  # a stale build: torch's operations, as without one
        return None
    return None if lanes is None else rbf_fused.FusedKernel(learner, "exact", mkl, lanes)


def _probe(cls, cfg, env, mkl, lanes: int) -> bool:
    """Torch's operations against the C passes on the same random steps, bit for bit."""
    rows = min(env.batch_size, NUMPY_ROWS + 16)  # above NUMPY_ROWS: torch's φ, as at large B
    small = dataclasses.replace(env, batch_size=rows, seeds=list(env.seeds[:rows]),
                                reinit_observation=env.reinit_observation[:rows])  # fmt: skip
    ops, c = cls(cfg, small, replica=False), cls(cfg, small, replica=False)
    c._fused = rbf_fused.FusedKernel(c, "exact", mkl, lanes)
    g = torch.Generator().manual_seed(0)
    for m in (ops, c):
        m.wants_td_direction = True
    for name in ("critic_weight", "actor_weight"):
        w = torch.rand(getattr(ops, name).shape, generator=g, dtype=torch.float64) * 2 - 1
        getattr(ops, name).copy_(w)
        getattr(c, name).copy_(w)
    centres = ops.features.axis_centres
    lo, hi = centres.amin(-1), centres.amax(-1)
    obs = lo + (hi - lo) * (2 * torch.rand(rows, len(lo), generator=g, dtype=torch.float64) - 0.5)
    with torch.inference_mode():
        for step in range(PROBE_STEPS):
            tds = [TensorDict({"observation": obs.clone()}, batch_size=[rows]) for _ in "ab"]
            for m, td in zip((ops, c), tds):
                m.act(td)
            nxt = obs + 0.1 * torch.randn(obs.shape, generator=g, dtype=torch.float64)
            failed = torch.rand(rows, generator=g) < 0.3
            reward = torch.rand(rows, generator=g, dtype=torch.float64)
            if step == 2:  # a diverged row: NaN in the state and the reward
                nxt[0], reward[0], failed[0] = math.nan, math.nan, True
            for m, td in zip((ops, c), tds):
                step_td = {"observation": nxt.clone(), "reward": reward.clone(),
                           "terminated": failed.clone()}  # fmt: skip
                td["next"] = TensorDict(step_td, batch_size=[rows])
                m.update(td)
            keys = ("features", "state_value", "noise_std", "action", "td_error", "td_direction")
            if not all(_same(tds[0][k], tds[1][k]) for k in keys):
                return False
            if not all(
                _same(getattr(ops, n), getattr(c, n)) for n in ("critic_weight", "actor_weight")
            ):
                return False
            obs = torch.where(failed[:, None], small.reinit_observation, nxt)  # re-initialised
    return True


def _same(a: torch.Tensor, b: torch.Tensor) -> bool:
    """Bit for bit (−0.0 is not 0.0), NaN where NaN (a NaN's payload aside)."""
    a, b = a.reshape(-1).double(), b.reshape(-1).double()
    nan = a.isnan()
    if not torch.equal(nan, b.isnan()):
        return False
    return torch.equal(a[~nan].view(torch.int64), b[~nan].view(torch.int64))

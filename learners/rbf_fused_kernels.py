"""The compiled RBF passes, through ctypes: ``fused`` (``learners/_rbf_fused.c``, the passes
of ``learner.kernel: fused``) and ``exact`` (``learners/_rbf_exact.c``, the torch kernel's
operations bit for bit, see :mod:`learners.rbf_exact`).

The C extensions are built when the package is installed (``pip install -e .`` with a C
compiler; setup.py marks them optional, so an install without one still succeeds:
``kernel=fused`` is then refused in one line, and the torch kernel runs its torch operations).
:class:`Kernel` mirrors the C ``kernel_t`` both builds share: what stays between steps
(buffers, constants, switches), filled once; a call passes only the step's own arrays.
"""

from __future__ import annotations

import ctypes
from importlib import import_module
from importlib.util import find_spec

EXTENSIONS = {"fused": "learners._rbf_fused", "exact": "learners._rbf_exact"}
SOURCES = {"fused": "learners/_rbf_fused.c", "exact": "learners/_rbf_exact.c"}
_P, _I, _D = ctypes.c_void_p, ctypes.c_int64, ctypes.c_double


class Kernel(ctypes.Structure):
    """The C ``kernel_t``: pointers, then 64-bit integers, then doubles (no padding)."""

    _fields_ = [
        *((name, _P) for name in ("grid", "counts", "p", "cache_obs", "cache_value", "cache_pre",
                                  "w", "w_a", "reinit_phi", "critic_trace", "actor_trace",
                                  "gain", "centres", "vexp", "vtanh", "scratch", "fresh",
                                  "members")),
        *((name, _I) for name in ("b", "d", "k", "nu", "n_max", "reinit_rows", "clip", "mode",
                                  "normalized", "tanh_gradient", "lanes")),
        *((name, _D) for name in ("sigma0", "v_max", "floor_", "u_max", "gamma", "critic_lr",
                                  "actor_lr", "penalty", "critic_decay", "actor_decay",
                                  "alpha")),
    ]  # fmt: skip


def available(build: str = "fused") -> bool:
    """Whether the ``build`` extension (fused or exact) was built (checked without loading it)."""
    return find_spec(EXTENSIONS[build]) is not None


def load(build: str = "fused") -> ctypes.CDLL:
    """The ``build`` extension's shared library, with its functions' argument types;
    ImportError, in words a user can act on, where it was not built or was built from another
    C source."""
    if not available(build):
        raise ImportError(f"{build} needs its C extension: pip install with a C compiler")
    lib = ctypes.CDLL(import_module(EXTENSIONS[build]).__file__)
    lib.rbf_kernel_size.restype, lib.rbf_kernel_size.argtypes = _I, []
    if lib.rbf_kernel_size() != ctypes.sizeof(Kernel):  # C and Python from different versions
        raise ImportError(
            f"{EXTENSIONS[build]} was built from another version of {SOURCES[build]}; "
            "rebuild it: pip install -e ."
        )
    kernel = ctypes.POINTER(Kernel)
    # rbf_act(K, obs, cached, phi, noise, value, sigma, u)
    lib.rbf_act.argtypes = [kernel, _P, _I, _P, _P, _P, _P, _P]
    # rbf_update(K, phi, next_obs, reward, failed, noise, next_phi, store, direction, delta)
    lib.rbf_update.argtypes = [kernel, _P, _P, _P, _P, _P, _P, _I, _P, _P]
    # rbf_features(K, x, n, out): φ of n rows
    lib.rbf_features.argtypes = [kernel, _P, _I, _P]
    lib.rbf_act.restype = lib.rbf_update.restype = lib.rbf_features.restype = None
    return lib

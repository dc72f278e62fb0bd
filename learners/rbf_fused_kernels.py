"""The compiled RBF passes: ``fused`` (``learners/_rbf_fused.c``, the passes of
``learner.kernel: fused``) and ``exact`` (``learners/_rbf_exact.c``, the torch kernel's
operations bit for bit, see :mod:`learners.rbf_exact`). ctypes fills their struct and calls
``rbf_features``; a step's two passes are the modules' own functions ``act`` and ``update``
(``learners/_rbf_module.h``).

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
    """The ``build`` extension's shared library, ``rbf_features`` with its argument types;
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
    # rbf_features(K, x, n, out): φ of n rows (the passes: the module's act and update)
    lib.rbf_features.argtypes = [ctypes.POINTER(Kernel), _P, _I, _P]
    lib.rbf_features.restype = None
    return lib

"""The compiled RBF passes of ``learner.kernel: fused`` (``learners/_rbf_fused.c``). ctypes
fills their struct and calls ``rbf_features``; a step's two passes are the module's own
functions ``act`` and ``update``.

The C extensions are built when the package is installed (``pip install -e .`` with a C
compiler; setup.py marks them optional, so an install without one still succeeds:
``kernel=fused`` is then refused in one line).
:class:`Kernel` mirrors the C ``kernel_t``: what stays between steps
(buffers, constants, switches), filled once; a call passes only the step's own arrays.
"""

from __future__ import annotations

import ctypes
from importlib import import_module
from importlib.util import find_spec

EXTENSION, SOURCE = "learners._rbf_fused", "learners/_rbf_fused.c"
_P, _I, _D = ctypes.c_void_p, ctypes.c_int64, ctypes.c_double


class Kernel(ctypes.Structure):
    """The C ``kernel_t``: pointers, then 64-bit integers, then doubles (no padding)."""

    _fields_ = [
        *((name, _P) for name in ("grid", "counts", "p", "cache_obs", "cache_value", "cache_pre",
                                  "w", "w_a", "reinit_phi", "critic_trace", "actor_trace",
                                  "gain")),
        *((name, _I) for name in ("b", "d", "k", "nu", "n_max", "reinit_rows", "clip", "mode",
                                  "normalized", "tanh_gradient")),
        *((name, _D) for name in ("sigma0", "v_max", "floor_", "u_max", "gamma", "critic_lr",
                                  "actor_lr", "penalty", "critic_decay", "actor_decay",
                                  "alpha")),
    ]  # fmt: skip


def available() -> bool:
    """Whether the extension was built (checked without loading it)."""
    return find_spec(EXTENSION) is not None


def load() -> ctypes.CDLL:
    """The extension's shared library, ``rbf_features`` with its argument types; ImportError,
    in words a user can act on, where it was not built or was built from another C source."""
    if not available():
        raise ImportError("fused needs its C extension: pip install with a C compiler")
    lib = ctypes.CDLL(import_module(EXTENSION).__file__)
    lib.rbf_kernel_size.restype, lib.rbf_kernel_size.argtypes = _I, []
    if lib.rbf_kernel_size() != ctypes.sizeof(Kernel):  # C and Python from different versions
        raise ImportError(
            f"{EXTENSION} was built from another version of {SOURCE}; rebuild it: pip install -e ."
        )
    # rbf_features(K, x, n, out): φ of n rows (the passes: the module's act and update)
    lib.rbf_features.argtypes = [ctypes.POINTER(Kernel), _P, _I, _P]
    lib.rbf_features.restype = None
    return lib

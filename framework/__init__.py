"""pinrl's core: the Pinocchio-driven TorchRL environment, registries, trainer, outputs and CLI."""

import os

# torch and Pinocchio each bring an OpenMP runtime. With the default (active, spinning) wait
# policy the idle threads of one spin while the other's parallel region waits for a core:
# measured here, a 64-seed run took 10x longer. Passive waiting must be set before either
# runtime starts, i.e. before torch or pinocchio is imported; a user's own setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

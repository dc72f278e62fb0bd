"""pinrl's core: the Pinocchio-driven TorchRL environment, registries, trainer, outputs and CLI.

Importing it changes nothing in the process: the console scripts set ``OMP_WAIT_POLICY``
(:func:`framework.tools.entry.set_omp_wait_policy`) before torch starts; a program that imports
pinrl itself calls that first, or sets the variable in its environment.
"""

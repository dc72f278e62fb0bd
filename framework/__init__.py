"""pinrl's core: the Pinocchio-driven TorchRL environment, registries, trainer, outputs and CLI."""

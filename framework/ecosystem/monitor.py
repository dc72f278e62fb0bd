"""A run's learning signals streamed to TensorBoard or W&B, through TorchRL's loggers.

``log.backend=csv`` (the default) writes pinrl's own record only: metrics.csv and stats.csv,
the source of truth. ``tensorboard`` and ``wandb`` add, while the run learns, a
``torchrl.record.loggers`` logger in the run directory (``tensorboard/``, ``wandb/``):

- every ``log.scalars_every`` control steps, per logged member i (``log.members``):
  ``member_i/value`` (V̂), ``td_error`` (δ), ``noise_std`` (σ), the torques (metrics.csv's
  names, e.g. ``u`` or ``u_knee``), ``failures``
  (so far) and ``success_so_far`` (1 if it has not failed in the last half of the time so far);
- with several seeds, the latest stats row: ``seeds/<signal>_q10|q50|q90`` (the seed
  quantiles of stats.csv), ``seeds/failures_median`` and ``seeds/success_so_far`` (the rate);
- at the end: the run's config as hyperparameters, summary.json's rates as ``summary/…``
  scalars, and every figure as an image.

The x axis is the control step. W&B works offline with ``WANDB_MODE=offline``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf


def flat_config(cfg) -> dict:
    """The config as one level of ``a.b`` keys with int, float, str or bool values."""
    out = {}

    def walk(node, prefix: str) -> None:
        for key, value in node.items():
            name = f"{prefix}{key}"
            if isinstance(value, dict):
                walk(value, f"{name}.")
            elif isinstance(value, bool | int | float | str):
                out[name] = value
            else:
                out[name] = str(value)

    walk(OmegaConf.to_container(OmegaConf.structured(cfg)), "")
    return out


class Monitor:
    """The TorchRL logger of one run and what pinrl sends it (module doc)."""

    def __init__(self, cfg, run_dir: Path, action_names: list[str]):
        from torchrl.record.loggers import get_logger

        self.cfg, self.backend = cfg, cfg.log.backend
        self.every = cfg.log.scalars_every
        self.members = min(cfg.log.members, cfg.num_seeds)
        self.actions = list(action_names)
        kwargs = {}
        if self.backend == "wandb":
            kwargs["wandb_kwargs"] = {"project": "pinrl", "log_env_packages": False}
        name = self.backend  # the subdirectory of the run directory
        self.logger = get_logger(self.backend, str(run_dir), name, **kwargs)

    def record(self, k: int, td, failures: torch.Tensor, failure_steps: list[list[int]],
               stats: torch.Tensor | None) -> None:  # fmt: skip
        """Step k's scalars: the logged members' signals, then the seeds' latest quantiles."""
        log, rows = self.logger.log_scalar, self.cfg.num_envs
        ok = np.array([not s or s[-1] < k / 2 for s in failure_steps])
        value, delta, sigma = td["state_value"], td["td_error"], td["noise_std"]
        action = td["action"]
        for i in range(self.members):
            r, tag = i * rows, f"member_{i}"
            log(f"{tag}/value", float(value[r]), step=k)
            log(f"{tag}/td_error", float(delta[r]), step=k)
            log(f"{tag}/noise_std", float(sigma[r]), step=k)
            for j, name in enumerate(self.actions):
                log(f"{tag}/{name}", float(action[r, j]), step=k)
            log(f"{tag}/failures", float(failures[i]), step=k)
            log(f"{tag}/success_so_far", float(ok[i]), step=k)
        if stats is not None:
            from framework.run_result import STAT_QUANTILES, STAT_SIGNALS

            row = stats[min(k // self.cfg.log.stats_every, len(stats) - 1)]
            for s, signal in enumerate(STAT_SIGNALS):
                for q, quantile in enumerate(STAT_QUANTILES):
                    log(f"seeds/{signal}_q{round(100 * quantile)}", float(row[s, q]), step=k)
            log("seeds/failures_median", float(failures.double().median()), step=k)
            log("seeds/success_so_far", float(ok.mean()), step=k)

    def finish(self, summary: dict, figures: Path | None) -> None:
        """The config as hyperparameters, the summary's rates and the figures; then close."""
        steps = summary.get("steps", 0)
        for key in ("success_rate", "failures_median", "basin_median", "basin_vs_lqr_median"):
            if isinstance(summary.get(key), int | float):
                self.logger.log_scalar(f"summary/{key}", float(summary[key]), step=steps)
        self.logger.log_hparams(flat_config(self.cfg))
        for png in sorted(figures.glob("*.png")) if figures and figures.is_dir() else []:
            self._image(png.stem, png, steps)
        self.close()

    def _image(self, tag: str, path: Path, step: int) -> None:
        experiment = self.logger.experiment
        if self.backend == "tensorboard":
            from PIL import Image

            pixels = np.asarray(Image.open(path).convert("RGB"))
            experiment.add_image(f"figures/{tag}", pixels, step, dataformats="HWC")
        else:
            import wandb

            experiment.log({f"figures/{tag}": wandb.Image(str(path))})

    def close(self) -> None:
        """Flush and close the backend (TensorBoard's event file, the W&B run)."""
        experiment = self.logger.experiment
        if self.backend == "tensorboard":
            experiment.close()
        else:
            experiment.finish()


def open_monitor(cfg, run_dir: Path, action_names: list[str]) -> Monitor | None:
    """The run's Monitor, or None for ``log.backend=csv``."""
    if cfg.log.backend == "csv":
        return None
    return Monitor(cfg, run_dir, action_names)

"""The basin on mismatched plants (``eval.perturb``): a learned controller beside the model-based
reference designed on the nominal model, on the same perturbed plants.

``eval.perturb.plants`` test plants are drawn from ``eval.perturb.seed`` (framework/plant.py):
the same for every member and run, as the test starts are. On each plant, every member's
deterministic policy and the reference (the LQR of the nominal model, or a swing-up's energy
controller) run from every test start of the evaluation (:mod:`framework.control.evaluation`),
each start with the same sensor noise for all of them; a start is held as in the nominal
evaluation. Then:

- ``basin_perturbed`` (per member): the fraction of the box's starts held, averaged over the
  plants;
- ``basin_perturbed_lqr`` (``_reference``): the reference's, on the same plants and starts;
- ``basin_perturbed_vs_lqr`` (per member): their ratio (None where the reference holds none).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch

from framework.control.basin import per_member
from framework.control.closed_loops import closed_loops, member_controller
from framework.control.horizon import check_horizon
from framework.control.reference import reference_controller
from framework.control.rollout import Controller
from framework.env import PinocchioEnv
from framework.evaluation_starts import test_starts
from framework.learner import Learner
from framework.plant import SCALES, SENSOR_STREAM, TORQUES, PlantConfig, PlantTable
from framework.plant_dynamics import Plants, check_plant, start_command
from framework.seeding import member_generator


@dataclass
class PerturbedBasin:
    """Held fractions of the box's starts per test plant: [N, B] of the members, [N] of the
    reference."""

    held: torch.Tensor
    held_reference: torch.Tensor | None
    reference: str
    """lqr, or reference (a task with a goal region)."""
    cfg: PlantConfig

    def summary(self) -> dict:
        """The summary.json fields (module doc)."""
        ref, basin = self.reference, self.held.mean(0)
        out = {"eval_perturb": plant_dict(self.cfg), **per_member(basin, "basin_perturbed")}
        if self.held_reference is None:
            return {**out, f"basin_perturbed_{ref}": None, f"basin_perturbed_vs_{ref}": None}
        base = float(self.held_reference.mean())
        ratio = basin / base if base > 0 else torch.full_like(basin, torch.nan)
        return {**out, f"basin_perturbed_{ref}": base,
                **per_member(ratio, f"basin_perturbed_vs_{ref}")}  # fmt: skip


def plant_dict(cfg: PlantConfig) -> dict:
    """The fields of ``cfg`` that differ from the defaults (JSON), and the plants and seed."""
    keep = {}
    for name, value in vars(cfg).items():
        if name in ("plants", "seed") or value != PlantConfig.__dataclass_fields__[name].default:
            keep[name] = list(value) if isinstance(value, list | tuple) else value
    return keep


def perturbed_basin(env: PinocchioEnv, learner: Learner, cfg) -> PerturbedBasin:
    """Every member's policy and the nominal reference on the test plants of ``cfg.perturb``
    (``cfg``: an EvalConfig)."""
    return _perturbed(env, [(member_controller(learner), learner.env_info.batch_size)], cfg)


def perturbed_controllers(env: PinocchioEnv, controllers: list[Controller],
                          cfg) -> PerturbedBasin:  # fmt: skip
    """:func:`perturbed_basin` of B deterministic controllers (one per member)."""
    return _perturbed(env, [(c, 1) for c in controllers], cfg)


def _perturbed(env, jobs: list[tuple[Controller, int]], cfg) -> PerturbedBasin:
    p, robot, dt = cfg.perturb, env.robot, env.dt
    bodies = check_plant(p, "eval.perturb", robot, dt)
    steps = check_horizon(cfg.seconds, robot, dt)
    starts = test_starts(cfg, robot)
    name, reference = reference_controller(robot, dt)
    table = PlantTable(p, robot.model, bodies, robot.actuated_dofs, p.bank())
    controllers = [*jobs, *([(reference, 1)] if reference is not None else [])]
    n, b = len(table), sum(c for _, c in jobs)
    held = torch.zeros(n, b, dtype=torch.float64)
    held_ref = None if reference is None else torch.zeros(n, dtype=torch.float64)
    box, u_start = starts.in_box, start_command(robot)
    for j in range(n):

        def plants(chunk, j=j) -> Plants:
            """Every row on plant j; a start's sensor noise the same for every controller."""
            start = torch.cat([c.reshape(-1) for _, c in chunk]).tolist()
            noise = [member_generator(p.seed, SENSOR_STREAM + 1000 * (i + 1) + 10**7 * j)
                     for i in start] if p.noise else []  # fmt: skip
            rows = np.full(len(start), j)
            return Plants(table, rows, p.latency_steps(dt), u_start, noise, env.state_dim)

        runs = closed_loops(env, controllers, starts, steps * dt, plants=plants)
        mine = torch.cat([o.held for o in runs[: len(jobs)]])
        held[j] = mine[:, box].double().mean(1)
        if held_ref is not None:
            held_ref[j] = runs[-1].held[0, box].double().mean()
    return PerturbedBasin(held, held_ref, name, p)


def perturbed_oracle(env: PinocchioEnv, cfg, search, count: int | None = None,
                     around: tuple[str, Controller] | None = None) -> dict:  # fmt: skip
    """The CEM oracle (:mod:`framework.control.oracle`) on each of the first ``count`` (None:
    all) test plants of ``cfg.perturb``, searching on the plant it is scored on:
    ``basin_perturbed_oracle``, the mean over them of the fraction of box starts some
    correction holds (a bound from below on what any controller, even one that knows the plant,
    holds there), and the reference's (or ``around``'s: :func:`~framework.control.oracle.
    oracle_basin`) on the same plants and starts."""
    from framework.control.oracle import oracle_basin

    p, robot, dt = cfg.perturb, env.robot, env.dt
    table = PlantTable(p, robot.model, check_plant(p, "eval.perturb", robot, dt),
                       robot.actuated_dofs, p.bank())  # fmt: skip
    u_start, n = start_command(robot), len(table) if count is None else min(count, len(table))
    held, held_ref, name = [], [], (around or reference_controller(robot, dt))[0]
    for j in range(n):

        def plants(rows: int, j=j) -> Plants:
            noise = [member_generator(p.seed, SENSOR_STREAM + 1000 * (i + 1) + 10**7 * j)
                     for i in range(rows)] if p.noise else []  # fmt: skip
            return Plants(table, np.full(rows, j), p.latency_steps(dt), u_start, noise,
                          env.state_dim)  # fmt: skip

        found = oracle_basin(env, cfg, search, plants, around)
        held.append(found["basin_oracle"])
        held_ref.append(found[f"basin_oracle_{name}"])
    return {"basin_perturbed_oracle": float(np.mean(held)),
            f"basin_perturbed_oracle_{name}": float(np.mean(held_ref)),
            "oracle_plants": n, "basin_perturbed_oracle_each": held,
            f"basin_perturbed_oracle_{name}_each": held_ref}  # fmt: skip


def scaled(cfg: PlantConfig, scale: float) -> PlantConfig:
    """``cfg`` with every range's deviation from the nominal value times ``scale`` (factors
    about 1, frictions about 0, the noise's σ times it; the latency kept for scale > 0, none at
    0): scale 0 is the nominal model, 1 is ``cfg``."""
    out = dataclasses.replace(cfg)
    for name in SCALES:
        r = getattr(cfg, name)
        if r is not None:
            setattr(out, name, [1.0 + scale * (float(x) - 1.0) for x in r])
    for name in TORQUES:
        r = getattr(cfg, name)
        if r is not None:
            setattr(out, name, [scale * float(x) for x in r])
    out.noise = scale * cfg.noise
    out.latency = cfg.latency if scale > 0 else 0.0
    return out

"""The basin on mismatched plants (``eval.perturb``): a learned controller beside the model-based
reference designed on the nominal model, on the same perturbed plants.

Each member b draws ``eval.perturb_plants`` test plants from its own stream (the same alone as
in a batch: framework/plant.py's schema). On plant j of member b, the member's deterministic
policy and the reference (the LQR of the nominal model, or a swing-up's energy controller) run
from every test start of the evaluation (:mod:`framework.control.evaluation`), seeing the same
sensor noise from the same start; a start is held as in the nominal evaluation. Then, per member:

- ``basin_perturbed``: the fraction of the box's starts held, averaged over its plants;
- ``basin_perturbed_lqr`` (``_reference``): the reference's, on the same plants and starts;
- ``basin_perturbed_vs_lqr``: their ratio (None where the reference holds none).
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
from framework.learner import Learner
from framework.plant import SCALES, TORQUES, PlantConfig, PlantTable
from framework.plant_dynamics import Plants, check_plant, start_command
from framework.seeding import member_generator
from framework.starts import test_starts

PERTURB_STREAM, PERTURB_SENSOR_STREAM = 16, 17
"""Member streams of the test plants and of their sensor noise (framework/seeding.py)."""


@dataclass
class PerturbedBasin:
    """Held fractions of the box's starts per test plant and member ([N, B] each)."""

    held: torch.Tensor
    held_reference: torch.Tensor | None
    reference: str
    """lqr, or reference (a task with a goal region)."""
    cfg: PlantConfig
    plants: int

    def summary(self) -> dict:
        """The summary.json fields (module doc)."""
        ref, basin = self.reference, self.held.mean(0)
        out = {"eval_perturb": plant_dict(self.cfg), "eval_perturb_plants": self.plants,
               **per_member(basin, "basin_perturbed")}  # fmt: skip
        if self.held_reference is None:
            return {**out, f"basin_perturbed_{ref}": None, f"basin_perturbed_vs_{ref}": None}
        base = self.held_reference.mean(0)
        ratio = torch.where(base > 0, basin / base, torch.nan)
        return {**out, **per_member(base, f"basin_perturbed_{ref}"),
                **per_member(ratio, f"basin_perturbed_vs_{ref}")}  # fmt: skip


def plant_dict(cfg: PlantConfig) -> dict:
    """The fields of ``cfg`` that are set (JSON)."""
    keep = {}
    for name, value in vars(cfg).items():
        if value is not None and value != PlantConfig.__dataclass_fields__[name].default:
            keep[name] = list(value) if isinstance(value, list | tuple) else value
    return keep


def perturbed_basin(env: PinocchioEnv, learner: Learner, cfg) -> PerturbedBasin:
    """Every member's policy and the nominal reference on each member's ``cfg.perturb_plants``
    test plants drawn from ``cfg.perturb`` (``cfg``: an EvalConfig)."""
    info = learner.env_info
    members = [(member_controller(learner), info.batch_size)]
    return _perturbed(env, members, info.seeds, cfg)


def perturbed_controllers(env: PinocchioEnv, controllers: list[Controller], seeds: list[int],
                          cfg) -> PerturbedBasin:  # fmt: skip
    """:func:`perturbed_basin` of B deterministic controllers (one per member, seeds[b]'s)."""
    return _perturbed(env, [(c, 1) for c in controllers], seeds, cfg)


def _perturbed(env, jobs: list[tuple[Controller, int]], seeds: list[int], cfg) -> PerturbedBasin:
    p, robot, dt = cfg.perturb, env.robot, env.dt
    bodies = check_plant(p, "eval.perturb", robot, dt)
    steps = check_horizon(cfg.seconds, robot, dt)
    starts = test_starts(cfg, robot)
    name, reference = reference_controller(robot, dt)
    b, n = len(seeds), int(cfg.perturb_plants)
    gens = [member_generator(s, PERTURB_STREAM) for s in seeds]
    table = PlantTable(p, robot.model, bodies, robot.actuated_dofs, gens)
    controllers = [*jobs, *([(reference, b)] if reference is not None else [])]
    first = np.cumsum([0, *(c for _, c in jobs)])[:-1].tolist() + [0]  # each job's member 0
    held = torch.zeros(n, b, dtype=torch.float64)
    held_ref = None if reference is None else torch.zeros(n, b, dtype=torch.float64)
    box, u_start = starts.in_box, start_command(robot)
    for j in range(n):
        if j:
            table.draw(np.arange(b))

        def plants(chunk, j=j) -> Plants:
            """Row (copy c, start i) of job k: member first[k] + c's plant j, its noise from the
            member's stream for start i (every job is in every chunk: picks are all starts)."""
            member = torch.cat([(f + torch.arange(c.shape[0])).repeat_interleave(c.shape[1])
                                for f, (_, c) in zip(first, chunk)]).numpy()  # fmt: skip
            start = torch.cat([c.reshape(-1) for _, c in chunk]).tolist()
            noise = [member_generator(seeds[m], PERTURB_SENSOR_STREAM + 1000 * (i + 1) + 10**7 * j)
                     for m, i in zip(member.tolist(), start)] if p.noise else []  # fmt: skip
            return Plants(table, member, p.latency_steps(dt), u_start, noise, env.obs_dim, False)

        runs = closed_loops(env, controllers, starts, steps * dt, plants=plants)
        mine = torch.cat([o.held for o in runs[: len(jobs)]])
        held[j] = mine[:, box].double().mean(1)
        if held_ref is not None:
            held_ref[j] = runs[-1].held[:, box].double().mean(1)
    return PerturbedBasin(held, held_ref, name, p, n)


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

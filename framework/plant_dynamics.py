"""Robots on their own plants (framework/plant.py) in one batch: the stepper and the env's part.

:class:`PlantDynamics` is :class:`~framework.dynamics.Dynamics` where each row r steps its plant
``plant_of_row[r]`` of a :class:`~framework.plant.PlantTable`: the rows that share a plant (an
evaluation's starts of one member's test plant) step in one ``pin.abaInParallel`` call on that
plant's model, from :data:`GROUP_PARALLEL` rows on, the rest one ``pin.aba`` each (the rows
sorted by plant once while their plants stay the same: :class:`Grouping`); the friction torque
of each row's plant is added to τ in every integrator stage. The env's sensors ask it for
their ABA (:meth:`PlantDynamics.sensed_acceleration`), which the next step's first stage takes.

:class:`Plants` is what the env keeps besides: which plant each row steps, the commands waiting
out the latency, the actuator gains, and the sensor noise.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import torch

from framework.dynamics import Dynamics, aba_key
from framework.errors import ConfigError
from framework.plant import (
    PICK_STREAM,
    PLANT_STREAM,
    SENSOR_STREAM,
    PlantConfig,
    PlantTable,
    friction_torque,
)
from framework.seeding import NoiseTable, row_generators

GROUP_PARALLEL = 16
"""Rows of one plant from which its ABA is one ``pin.abaInParallel`` call (~12 µs a call here,
against ~4 µs a robot: at 16 rows the call costs 1.2× the robot's share)."""


def groups(plants: np.ndarray) -> tuple[np.ndarray | None, list[tuple[int, int, int]]]:
    """(order, [(plant, lo, hi), …]): the rows sorted by plant (``order``, None where they
    already are), and each plant's run lo:hi of the sorted rows; so each plant's rows are one
    contiguous block, gathered once and stepped without copies."""
    if len(plants) == 0:
        return None, []
    if plants.min() == plants.max():
        return None, [(int(plants[0]), 0, len(plants))]
    order = np.argsort(plants, kind="stable")
    ranked = plants[order]
    cuts = [0, *(np.flatnonzero(np.diff(ranked)) + 1).tolist(), len(plants)]
    runs = [(int(ranked[lo]), lo, hi) for lo, hi in zip(cuts[:-1], cuts[1:])]
    return (None if (np.diff(order) == 1).all() else order), runs


class Grouping:
    """:func:`groups` of the last plants asked, kept while they are the same (a step's stages
    ask about the same rows: one sort a step, not one a stage)."""

    def __init__(self):
        self._key: bytes | None = None
        self._groups: tuple | None = None

    def __call__(self, plants: np.ndarray) -> tuple[np.ndarray | None, list[tuple[int, int, int]]]:
        key = plants.tobytes()
        if key != self._key:
            self._key, self._groups = key, groups(plants)
        return self._groups


def by_plant(plants: np.ndarray, out, fill, *arrays, grouping=groups) -> None:
    """Fill ``out`` [B, …] (numpy or torch) plant by plant: ``fill(p, out_rows, *rows)`` for
    each plant p's rows of ``arrays`` (``grouping``, :func:`groups` or a :class:`Grouping`:
    sorted by plant, gathered once, so each plant's rows are one contiguous block; scattered
    back in row order)."""
    order, runs = grouping(plants)
    if order is None:
        for p, lo, hi in runs:
            fill(p, out[lo:hi], *(x[lo:hi] for x in arrays))
        return
    index = order if isinstance(out, np.ndarray) else torch.from_numpy(order)
    arrays = [x[index] for x in arrays]
    sorted_out = out[index]
    for p, lo, hi in runs:
        fill(p, sorted_out[lo:hi], *(x[lo:hi] for x in arrays))
    out[index] = sorted_out


class PlantDynamics(Dynamics):
    """ẍ = ABA_r(q, v, Sᵀ(g u) + τ_f(v)) of B robots, row r on its own plant (module doc).

    Args:
        model: the nominal model.
        batch_size: B.
        plants: the env's :class:`Plants` (which plant each row steps, as it changes).
    """

    def __init__(self, model: pin.Model, batch_size: int, plants: Plants,
                 parallel_threshold: int = 64):  # fmt: skip
        super().__init__(model, batch_size, parallel_threshold)
        self.plants, self.table = plants, plants.table
        self.rows: np.ndarray | None = None
        """The rows being stepped (a closed loop may step only its live robots); None: all."""
        self._cache: dict[int, tuple] = {}  # plant → (its model, a data, its pool or None)
        self._sensed: tuple | None = None  # the sensors' (key, a), used once (sensed_acceleration)
        self._grouping = Grouping()
        cfg = self.table.cfg
        self._friction = cfg.damping is not None or cfg.friction is not None

    def step(self, q, v, tau, dt, integrator="rk4", substeps=1, rows=None):
        """:meth:`Dynamics.step` of the rows ``rows`` (indices into the batch; None: all)."""
        self.rows = None if rows is None else np.asarray(rows)
        try:
            return super().step(q, v, tau, dt, integrator, substeps)
        finally:
            self.rows = None

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Each row's ABA on its plant, τ plus the plant's friction torque; the sensors' where
        they asked it at exactly these inputs and plants (:meth:`sensed_acceleration`)."""
        plants = self.plants.of(self.rows)
        memo, self._sensed = self._sensed, None
        if memo is not None and memo[0] == aba_key(q, v, tau, plants):
            return memo[1]
        t = self.table
        tau = self.with_friction(v, tau, plants)
        if not t.cfg.inertias:
            return super().acceleration(q, v, tau)
        a = np.empty_like(v)
        by_plant(plants, a, self._aba, q, v, tau, grouping=self._grouping)
        return a

    def with_friction(self, v: np.ndarray, tau: np.ndarray, plants: np.ndarray) -> np.ndarray:
        """τ + τ_f(v) [n, nv] of rows on ``plants`` [n]: the joint torque their plants feel."""
        if not self._friction:
            return tau
        t = self.table
        return tau + friction_torque(v, t.damping[plants], t.friction[plants],
                                     t.cfg.friction_velocity)  # fmt: skip

    def sensed_acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
                            rows: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
        """:meth:`acceleration` of ``rows`` (None: all) for the sensors the env reads at the
        start of a period, kept once: the integrator's first stage at these inputs is this a."""
        self.rows = None if rows is None else np.asarray(rows)
        try:
            a = self.acceleration(q, v, tau)
            self._sensed = (aba_key(q, v, tau, self.plants.of(self.rows)), a)
        finally:
            self.rows = None
        return a

    def _aba(self, p: int, a: np.ndarray, q: np.ndarray, v: np.ndarray, tau: np.ndarray):
        """a = ABA of plant p at its rows (one pin.abaInParallel call from GROUP_PARALLEL)."""
        model, data, pool = self._plant(p, len(q))
        if pool is not None:
            pin.abaInParallel(1, pool, q.T, v.T, tau.T, a.T)
        else:
            for i in range(len(q)):
                a[i] = pin.aba(model, data, q[i], v[i], tau[i])

    def _plant(self, p: int, rows: int) -> tuple:
        """(model, data, pool or None) of plant p, rebuilt after the plant is drawn anew."""
        model = self.table.plant_model(p)
        held = self._cache.get(p)
        if held is None or held[0] is not model or (held[2] is None and rows >= GROUP_PARALLEL):
            pool = pin.ModelPool(model, 1) if rows >= GROUP_PARALLEL else None
            held = (model, model.createData(), pool)
            self._cache[p] = held
        return held


class Plants:
    """The env's plant state: each row's plant, its pending commands and its sensor noise.

    Args:
        table: the plants' parameters.
        plant_of_row: [B] the plant of each row.
        latency: k, the commands' delay in control periods.
        u_start: [nu] the command a robot gets in its first k periods after a start.
        noise_generators: one per row, for the sensor noise (used if the noise σ > 0).
        obs_dim: the observation's size.
        picks: one generator per row: at each of its starts the row picks one of the table's
            plants from it (training on a sample of plants).
        redraw: at each of its starts the row's own plant (``plant_of_row`` = its index) is
            drawn anew (training with ``plants: null``).
    """

    def __init__(self, table: PlantTable, plant_of_row: np.ndarray, latency: int,
                 u_start: np.ndarray, noise_generators: list[torch.Generator], obs_dim: int,
                 picks: list[torch.Generator] | None = None, redraw: bool = False):  # fmt: skip
        self.table, self.picks, self.redraw = table, picks, redraw
        self.plant_of_row = np.array(plant_of_row, dtype=np.int64)
        """[B] the plant each row steps."""
        b = len(self.plant_of_row)
        self.latency, self.u_start = int(latency), np.asarray(u_start, dtype=np.float64)
        self.pending = np.broadcast_to(self.u_start, (b, self.latency, len(self.u_start))).copy()
        """[B, k, nu]: each row's commands not yet acting, oldest first."""
        self.sigma = float(table.cfg.noise)
        self.noise = NoiseTable([], obs_dim, generators=noise_generators) if self.sigma else None
        self._eps = None if self.noise is None else self.noise.next()
        """The sensor noise ε [B, d] of the current period: every observation until the next
        command reads it (so a re-initialised robot's or a resumed run's is the same)."""
        if picks is not None:
            self._pick(np.arange(b))

    def of(self, rows: np.ndarray | None = None) -> np.ndarray:
        """The plants of ``rows`` (None: every row's)."""
        return self.plant_of_row if rows is None else self.plant_of_row[rows]

    def _pick(self, rows: np.ndarray) -> None:
        n = len(self.table)
        for r in rows.tolist():
            self.plant_of_row[r] = int(torch.randint(n, (1,), generator=self.picks[r]))

    @property
    def gains(self) -> bool:
        """Whether the actuator gains vary."""
        return self.table.cfg.gain is not None

    def act(self, u: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """The commands acting now [n, nu] on ``rows`` (None: all), given the new ones u: those
        of k periods before (:attr:`pending`), times each row's plant gain. The period's end
        is read with new sensor noise."""
        if self.noise is not None:
            self._eps = self.noise.next()
        if self.latency:
            sel = slice(None) if rows is None else rows
            queue = self.pending[sel]
            acting = queue[:, 0].copy()
            queue = np.concatenate((queue[:, 1:], u[:, None]), axis=1)
            self.pending[sel] = queue
            u = acting
        if self.gains:
            u = u * self.table.gain[self.of(rows)]
        return u

    def sense(self, obs: torch.Tensor) -> torch.Tensor:
        """The observation [B, d] the controller sees: x + σ ε (x itself without noise)."""
        if self._eps is None:
            return obs
        return obs + self.sigma * self._eps

    def restart(self, mask: np.ndarray | None = None) -> None:
        """Rows in ``mask`` (None: all) start again: their pending commands are u*, and (in
        training) they pick a plant, or their own is drawn anew."""
        rows = np.arange(len(self.plant_of_row)) if mask is None else np.flatnonzero(mask)
        if self.latency:
            self.pending[rows] = self.u_start
        if self.picks is not None:
            self._pick(rows)
        elif self.redraw and len(rows):
            self.table.draw(self.plant_of_row[rows])

    def state_dict(self) -> dict:
        """The plants, each row's, its pending commands, the picks' and the noise's state."""
        return {"table": self.table.state_dict(), "pending": torch.tensor(self.pending),
                "plant_of_row": torch.tensor(self.plant_of_row),
                "picks": [g.get_state() for g in self.picks or []],
                "noise": None if self.noise is None else self.noise.get_extra_state(),
                "eps": None if self._eps is None else self._eps.clone()}  # fmt: skip

    def load_state_dict(self, state: dict) -> None:
        """Inverse of :meth:`state_dict`."""
        self.table.load_state_dict(state["table"])
        self.pending[...] = state["pending"].numpy()
        self.plant_of_row[...] = state["plant_of_row"].numpy()
        for g, st in zip(self.picks or [], state["picks"]):
            g.set_state(st)
        if self.noise is not None:
            self.noise.set_extra_state(state["noise"])
            self._eps = state["eps"].clone()


def check_plant(cfg: PlantConfig, prefix: str, robot, dt: float) -> list[int]:
    """:meth:`PlantConfig.validate`, and refuse per-robot dynamics on a robot whose stepper is
    not ABA (:attr:`Robot.plant_dynamics`: a contact model): the bodies whose inertias are drawn."""
    bodies = cfg.validate(prefix, robot.model, dt)
    if not robot.plant_dynamics:
        for name in ("mass", "com", "inertia", "damping", "friction"):
            if getattr(cfg, name) is not None:
                why = f"{robot.cfg.name} steps its own dynamics (not ABA), with no per-robot plant"
                raise ConfigError(f"{prefix}.{name}", list(getattr(cfg, name)),
                                  f"null ({why}; latency, gain and noise apply)")  # fmt: skip
    return bodies


def start_command(robot) -> np.ndarray:
    """u* [nu], the command a robot gets while its first commands wait out the latency: the
    equilibrium's (gravity compensation S·RNEA(q*, 0, 0) by default, as the linearisation's)."""
    q, v, *u = robot.equilibrium()
    if u:
        return np.asarray(u[0], dtype=np.float64).reshape(-1).copy()
    q, v = np.asarray(q, dtype=np.float64), np.asarray(v, dtype=np.float64)
    return pin.rnea(robot.model, robot.model.createData(), q, v, 0 * v)[robot.actuated_dofs]


def training_plants(cfg: PlantConfig, robot, seeds: list[int], num_envs: int,
                    dt: float) -> Plants | None:  # fmt: skip
    """``robot.randomize``: at each of its starts, row b·K + j (member b's robot j) picks one
    of the ``plants`` shared plants from its own stream, or (``plants: null``) draws its own anew
    from it; its sensor noise comes from another of its streams. None if nothing is randomised."""
    bodies = check_plant(cfg, "robot.randomize", robot, dt)  # refused even where unused
    if not cfg.active:
        return None
    own = cfg.plants is None
    gens = row_generators(seeds, num_envs, PLANT_STREAM) if own else cfg.bank()
    table = PlantTable(cfg, robot.model, bodies, robot.actuated_dofs, gens)
    obs = robot.observation(*[x[None] for x in robot.initial_state()])
    noise = row_generators(seeds, num_envs, SENSOR_STREAM) if cfg.noise else []
    picks = None if own else row_generators(seeds, num_envs, PICK_STREAM)
    rows = len(seeds) * num_envs
    return Plants(table, np.arange(rows) if own else np.zeros(rows), cfg.latency_steps(dt),
                  start_command(robot), noise, obs.shape[-1], picks, redraw=own)  # fmt: skip

"""Model errors: each robot's plant parameters, drawn in training (``robot.randomize``) and for
the test plants of an evaluation (``eval.perturb``), with one schema (:class:`PlantConfig`).

A plant is the nominal model with:

- **link inertias**: each body in ``links`` (default: every body with mass) has its mass scaled
  by s_m ~ U(mass), the lever c of its centre of mass from its joint by s_c ~ U(com), and its
  rotational inertia about the centre of mass by s_m · s_I, s_I ~ U(inertia): a density change
  and a shape change, positive definite for s > 0;
- **joint friction**, a torque term on every dof: τ_f = −d v − c tanh(v / v_c), viscous
  d ~ U(damping) and Coulomb c ~ U(friction), smoothed over v_c = ``friction_velocity``
  (Pinocchio 4's ``JointFrictionConstraintModel`` belongs to its constrained solvers; the ABA
  steppers here take the torque term, in each integrator stage);
- **actuator gain** g ~ U(gain) per actuator: the joint gets g u for the command u;
- **latency**: a command acts ``latency`` s (a whole number k of control periods) after the
  observation it was computed from; the robot gets the command of k periods before, and, in
  its first k periods after a start, the equilibrium's u*;
- **sensor noise**: the controller sees x + σ ε, ε ~ N(0, I) per observation entry.

The plants are a sample of ``plants`` drawn from ``seed``, shared by every member and run, as
the evaluation's test starts are (``eval.seed``): an evaluation tests every controller on each of
them (``eval.perturb``); in training (``robot.randomize``) each robot takes one of them at each
of its starts, picked from its own stream (so a member does not depend on its batch). Robots on
one plant step in one batched call. ``plants: null`` (training only) draws a new plant for each
start instead, from the robot's own stream: exact, at one ABA call per robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import torch

from framework.errors import ConfigError
from framework.seeding import member_generator

PLANT_STREAM, PICK_STREAM, SENSOR_STREAM = 14, 15, 16
"""Stream numbers of the plants, a robot's picks among them and its sensor noise
(framework/seeding.py)."""
SCALES = ("mass", "com", "inertia", "gain")
"""The fields that scale a nominal value (a range of factors > 0)."""
TORQUES = ("damping", "friction")
"""The fields that add a torque term (a range of coefficients ≥ 0)."""


@dataclass
class PlantConfig:
    """Ranges of the plant parameters each robot draws (null: the nominal model's value)."""

    links: list[str] | None = None
    """Bodies whose inertia ``mass``, ``com`` and ``inertia`` scale; null: every body with
    mass. Each body draws its own factors."""
    mass: list[float] | None = None
    """[low, high] factor of each link's mass (its rotational inertia scales with it)."""
    com: list[float] | None = None
    """[low, high] factor of each link's centre-of-mass lever from its joint."""
    inertia: list[float] | None = None
    """[low, high] factor of each link's rotational inertia about its centre of mass."""
    damping: list[float] | None = None
    """[low, high] viscous friction d of every joint dof (N·m·s/rad or N·s/m): τ = −d v."""
    friction: list[float] | None = None
    """[low, high] Coulomb friction c of every joint dof (N·m or N): τ = −c tanh(v / v_c)."""
    friction_velocity: float = 0.05
    """v_c (rad/s or m/s), over which the Coulomb friction is smoothed."""
    gain: list[float] | None = None
    """[low, high] factor of each actuator's torque: the joint gets g u for the command u."""
    latency: float = 0.0
    """Seconds from an observation to its command acting: a whole number of control periods."""
    noise: float = 0.0
    """σ of the Gaussian noise on every observation entry the controller sees (≥ 0)."""
    plants: int | None = 16
    """How many plants are drawn (from ``seed``): the evaluation's test plants, or the ones a
    training robot picks from at each start; null (training only): a new plant at each start."""
    seed: int = 0
    """Seed of the plants: every member and run gets the same ones."""

    @property
    def active(self) -> bool:
        """Whether any parameter differs from the nominal model's."""
        ranges = (getattr(self, name) for name in (*SCALES, *TORQUES))
        return any(r is not None for r in ranges) or bool(self.latency) or bool(self.noise)

    @property
    def inertias(self) -> bool:
        """Whether the link inertias vary (each plant is then its own Pinocchio model)."""
        return any(getattr(self, name) is not None for name in ("mass", "com", "inertia"))

    def validate(self, prefix: str, model: pin.Model, dt: float) -> list[int]:
        """Refuse ranges that leave the model's domain (one line naming ``prefix.field``);
        return the indices of the bodies whose inertias are drawn."""
        for name in SCALES:
            _range(getattr(self, name), f"{prefix}.{name}", positive=True)
        for name in TORQUES:
            _range(getattr(self, name), f"{prefix}.{name}", positive=False)
        v_c = self.friction_velocity
        if not (isinstance(v_c, int | float) and math.isfinite(v_c) and v_c > 0):
            raise ConfigError(f"{prefix}.friction_velocity", v_c, "a finite number > 0 (rad/s)")
        lat = self.latency
        if not (isinstance(lat, int | float) and math.isfinite(lat) and lat >= 0):
            raise ConfigError(f"{prefix}.latency", lat, f"a whole number of periods ({dt} s) ≥ 0")
        if abs(lat / dt - round(lat / dt)) > 1e-9:
            raise ConfigError(f"{prefix}.latency", lat, f"a whole number of periods ({dt} s) ≥ 0")
        noise = self.noise
        if not (isinstance(noise, int | float) and math.isfinite(noise) and noise >= 0):
            raise ConfigError(f"{prefix}.noise", noise, "a finite σ ≥ 0")
        n, training = self.plants, prefix == "robot.randomize"
        if not ((n is None and training) or (isinstance(n, int) and n >= 1)):
            allowed = "an integer ≥ 1" + ", or null (a new plant per start)" * training
            raise ConfigError(f"{prefix}.plants", n, allowed)
        massive = [j for j in range(1, model.njoints) if model.inertias[j].mass > 0]
        if self.links is None:
            return massive
        names = list(model.names)
        bodies = []
        for link in self.links:
            if link not in names or names.index(link) not in massive:
                allowed = ", ".join(names[j] for j in massive)
                raise ConfigError(f"{prefix}.links", list(self.links), f"bodies of the model (by "
                                  f"their joint's name) with mass: {allowed}")  # fmt: skip
            bodies.append(names.index(link))
        return bodies

    def bank(self) -> list[torch.Generator]:
        """One generator per plant of the shared sample (``plants`` of them, from ``seed``)."""
        return [member_generator(self.seed, PLANT_STREAM + 1000 * p) for p in range(self.plants)]

    def latency_steps(self, dt: float) -> int:
        """k: the latency in control periods."""
        return round(self.latency / dt)


def _range(value, field: str, positive: bool) -> None:
    """Refuse a range that is not [low, high], finite, low ≤ high, and > 0 (``positive``:
    a factor of a mass, lever or inertia, or a gain) or ≥ 0 (a friction coefficient)."""
    if value is None:
        return
    allowed = "[low, high] with 0 < low ≤ high" if positive else "[low, high] with 0 ≤ low ≤ high"
    values = list(value) if isinstance(value, list | tuple) or hasattr(value, "__len__") else None
    if values is None or len(values) != 2 or not all(isinstance(x, int | float) for x in values):
        raise ConfigError(field, value, allowed)
    low, high = float(values[0]), float(values[1])
    if not (math.isfinite(low) and math.isfinite(high) and low <= high):
        raise ConfigError(field, values, allowed)
    if (positive and low <= 0) or low < 0:
        what = "a factor ≤ 0 leaves a mass or inertia ≤ 0" if positive else "friction < 0"
        raise ConfigError(field, values, f"{allowed} ({what})")


@dataclass(frozen=True)
class RowInertias:
    """Each row's link inertias, link k the body of joint k + 1 (the model's order), each in
    its joint's frame: the robots on their own plants, for sensors read in one call
    (:meth:`framework.robot.Robot.sensors_on_plants`)."""

    mass: np.ndarray
    """[B, n] kg."""
    lever: np.ndarray
    """[B, n, 3] the centre of mass, m."""
    inertia: np.ndarray
    """[B, n, 3, 3] the rotational inertia about the centre of mass, kg m²."""


class PlantTable:
    """G plants' parameters, each drawn from its own generator, and their Pinocchio models.

    Args:
        cfg: the ranges.
        model: the nominal model.
        bodies: the joint indices whose bodies' inertias are drawn (:meth:`PlantConfig.validate`).
        nu, actuated: the actuators and the dofs they drive.
        generators: one per plant.
    """

    def __init__(self, cfg: PlantConfig, model: pin.Model, bodies: list[int],
                 actuated: np.ndarray, generators: list[torch.Generator]):  # fmt: skip
        self.cfg, self.model, self.bodies = cfg, model, list(bodies)
        self.actuated = np.asarray(actuated)
        self.generators = generators
        g, n_links, nv = len(generators), len(self.bodies), model.nv
        self.scale = {name: np.ones((g, n_links)) for name in ("mass", "com", "inertia")}
        """Each plant's factors [G, links] of each body's mass, lever and inertia."""
        self.damping, self.friction = np.zeros((g, nv)), np.zeros((g, nv))
        """Each plant's viscous and Coulomb coefficients [G, nv]."""
        self.gain = np.ones((g, len(self.actuated)))
        """Each plant's actuator gains [G, nu]."""
        self._models: dict[int, pin.Model] = {}
        links = model.inertias[1:]
        self._nominal = (np.array([y.mass for y in links]), np.array([y.lever for y in links]),
                         np.array([y.inertia for y in links]))  # fmt: skip
        self.draw(np.arange(g))

    def __len__(self) -> int:
        return len(self.generators)

    def draw(self, plants: np.ndarray) -> None:
        """Draw the parameters of ``plants`` (indices) anew, each from its own generator: per
        plant the link factors (mass, com, inertia, each body in turn), damping, friction, gain."""
        cfg = self.cfg
        for p in np.asarray(plants).tolist():
            gen = self.generators[p]
            for name in ("mass", "com", "inertia"):
                if getattr(cfg, name) is not None:
                    self.scale[name][p] = _uniform(getattr(cfg, name), len(self.bodies), gen)
            if cfg.damping is not None:
                self.damping[p] = _uniform(cfg.damping, self.model.nv, gen)
            if cfg.friction is not None:
                self.friction[p] = _uniform(cfg.friction, self.model.nv, gen)
            if cfg.gain is not None:
                self.gain[p] = _uniform(cfg.gain, len(self.actuated), gen)
            self._models.pop(p, None)

    def plant_model(self, p: int) -> pin.Model:
        """Plant p's Pinocchio model: the nominal one with its bodies' inertias scaled."""
        model = self._models.get(p)
        if model is None:
            model = self.model.copy()
            for i, j in enumerate(self.bodies):
                nominal = self.model.inertias[j]
                s_m, s_c = self.scale["mass"][p, i], self.scale["com"][p, i]
                s_i = self.scale["inertia"][p, i]
                model.inertias[j] = pin.Inertia(s_m * nominal.mass, s_c * nominal.lever,
                                                s_m * s_i * nominal.inertia)  # fmt: skip
            self._models[p] = model
        return model

    def row_inertias(self, plants: np.ndarray) -> RowInertias:
        """The link inertias of rows on ``plants`` [B] (indices): :meth:`plant_model`'s
        products, every row at once."""
        mass, lever, inertia = (np.repeat(x[None], len(plants), axis=0) for x in self._nominal)
        links = np.asarray(self.bodies, dtype=np.int64) - 1
        s_m = self.scale["mass"][plants]
        mass[:, links] = s_m * self._nominal[0][links]
        lever[:, links] = self.scale["com"][plants][..., None] * self._nominal[1][links]
        s_i = s_m * self.scale["inertia"][plants]
        inertia[:, links] = s_i[..., None, None] * self._nominal[2][links]
        return RowInertias(mass, lever, inertia)

    def state_dict(self) -> dict:
        """Generator states and the parameters drawn, as tensors (a resumed run steps the same
        plants)."""
        arrays = {"damping": self.damping, "friction": self.friction, "gain": self.gain}
        return {"generators": [g.get_state() for g in self.generators],
                "scale": {k: torch.tensor(v) for k, v in self.scale.items()},
                **{k: torch.tensor(v) for k, v in arrays.items()}}  # fmt: skip

    def load_state_dict(self, state: dict) -> None:
        """Inverse of :meth:`state_dict`."""
        for g, s in zip(self.generators, state["generators"]):
            g.set_state(s)
        for k, v in state["scale"].items():
            self.scale[k][...] = v.numpy()
        self.damping[...], self.friction[...] = state["damping"].numpy(), state["friction"].numpy()
        self.gain[...] = state["gain"].numpy()
        self._models.clear()


def _uniform(bounds, n: int, gen: torch.Generator) -> np.ndarray:
    """n draws from U(low, high)."""
    low, high = float(bounds[0]), float(bounds[1])
    return (low + (high - low) * torch.rand(n, generator=gen, dtype=torch.float64)).numpy()


def friction_torque(v: np.ndarray, damping: np.ndarray, friction: np.ndarray,
                    v_c: float) -> np.ndarray:  # fmt: skip
    """τ_f = −d v − c tanh(v / v_c) [B, nv] (module doc)."""
    return -damping * v - friction * np.tanh(v / v_c)

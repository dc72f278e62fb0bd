"""The robot plugin API: a Pinocchio model plus the task defined on it.

A robot plugin subclasses :class:`Robot`, declares a config dataclass, and registers
itself with ``@ROBOTS.register("<name>")`` (in-tree) or through the ``pinrl.robots``
entry-point group (third-party). The env asks it for the model, the initial and
re-initial states, the reward and the failure predicate; all work on batched tensors.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin
import torch

from framework.dynamics import Dynamics
from framework.errors import ConfigError
from framework.plant import PlantConfig, RowInertias
from framework.registry import Registry
from framework.tasks import BALANCE, SwingUpConfig, task_class

ROBOTS: Registry[type[Robot]] = Registry("robot", "pinrl.robots", "robots")


@dataclass
class RobotConfig:
    """Fields every robot config has."""

    name: str = "???"
    """Registry key of the robot plugin (the Hydra option name)."""
    effort_limit: float | None = None
    """Override of the actuated joints' torque bound in N·m (N for a prismatic joint); null
    keeps the model's (URDF ``effort``)."""
    actuated_joints: list[str] | None = None
    """Names of the model's joints the actuators drive; null: every joint. The action u has one
    entry per degree of freedom of these joints, and the joint torques are τ = Sᵀu."""
    task: str = BALANCE
    """What the robot is asked to do: balance (hold the equilibrium), or another of its tasks
    (framework/tasks.py), e.g. swingup (from hanging or anywhere on the circle to upright)."""
    swingup: SwingUpConfig = field(default_factory=SwingUpConfig)
    """The swing-up task's fields (used when task=swingup)."""
    randomize: PlantConfig = field(default_factory=PlantConfig)
    """Model errors drawn in training: each robot's own plant (link masses, friction, gain,
    latency, sensor noise), drawn anew at each of its starts (framework/plant.py)."""


class RobotLoadError(ValueError):
    """A robot's model files cannot give a usable model; the message names the file or joint."""


def load_urdf(
    path: str | Path,
    field: str = "robot.urdf",
    gravity: float | None = None,
    root: type | None = None,
    check_meshes: bool = True,
) -> pin.Model:
    """``pin.buildModelFromUrdf`` with the mistakes users make turned into one-line errors.

    Checks that the file exists and parses, and (``check_meshes``) that every mesh it references
    exists (``package://`` paths are looked up above the URDF's folder). ``gravity``: g in m/s²
    along −z instead of Pinocchio's 9.81 (a benchmark's own value). ``root``: a Pinocchio joint
    class (e.g. ``pin.JointModelFreeFlyer``) for the root, instead of the URDF's fixed one.
    """
    path = Path(path)
    if not path.is_file():
        raise RobotLoadError(f"{field}={str(path)!r}: no such URDF file")
    try:
        tree = ElementTree.parse(path).getroot()
    except ElementTree.ParseError as exc:
        raise RobotLoadError(f"{field}={str(path)!r}: malformed URDF ({exc})") from None
    for mesh in tree.iter("mesh") if check_meshes else ():
        name = mesh.get("filename", "")
        if not _mesh_path(name, path).is_file():
            raise RobotLoadError(f"{field}={str(path)!r}: mesh {name!r} not found")
    try:
        args = (str(path),) if root is None else (str(path), root())
        model = pin.buildModelFromUrdf(*args)
    except Exception as exc:  # Pinocchio's parser: ValueError / RuntimeError with its reason
        raise RobotLoadError(f"{field}={str(path)!r}: Pinocchio cannot build it ({exc})") from None
    if gravity is not None:
        model.gravity.linear = np.array([0.0, 0.0, -gravity])
    return model


def _mesh_path(name: str, urdf: Path) -> Path:
    if name.startswith("package://"):
        rel = Path(name[len("package://") :])
        for base in [urdf.parent, *urdf.parents]:
            if (base / rel).is_file() or (base / Path(*rel.parts[1:])).is_file():
                return base / rel if (base / rel).is_file() else base / Path(*rel.parts[1:])
        return urdf.parent / rel
    if name.startswith("file://"):
        name = name[len("file://") :]
    p = Path(name)
    return p if p.is_absolute() else urdf.parent / p


def check_masses(model: pin.Model) -> None:
    """Every joint must move some mass, else M(q₀) has a zero diagonal and ABA divides by 0."""
    data = model.createData()
    mass_matrix = pin.crba(model, data, pin.neutral(model))
    for j in range(1, model.njoints):
        idx = model.joints[j].idx_v
        for k in range(model.joints[j].nv):
            if not mass_matrix[idx + k, idx + k] > 1e-12:
                raise RobotLoadError(
                    f"joint {model.names[j]!r} of model {model.name!r} moves a body with zero mass "
                    "and zero inertia: ABA is singular; give its child link an <inertial>"
                )


def dof_names(model: pin.Model) -> np.ndarray:
    """The joint name of each velocity dof [nv] (``<joint>_<k>`` for a joint with several)."""
    names = []
    for j in range(1, model.njoints):
        n = model.joints[j].nv
        names += [model.names[j]] if n == 1 else [f"{model.names[j]}_{k}" for k in range(n)]
    return np.array(names, dtype=object)


def actuated_dofs(model: pin.Model, joints: list[str] | None) -> np.ndarray:
    """Velocity indices of the dofs of ``joints`` (all if None), in the model's order.

    Raises ConfigError for an unknown joint name or an empty list.
    """
    if joints is None:
        return np.arange(model.nv)
    known = [model.names[j] for j in range(1, model.njoints)]
    if len(joints) == 0:
        raise ConfigError("robot.actuated_joints", [], f"null (all) or joint names of {known}")
    for name in joints:
        if name not in known:
            raise ConfigError("robot.actuated_joints", name, f"joints of the model: {known}")
    dofs = []
    for j in range(1, model.njoints):
        if model.names[j] in joints:
            dofs += range(model.joints[j].idx_v, model.joints[j].idx_v + model.joints[j].nv)
    return np.array(dofs, dtype=np.int64)


def check_efforts(model: pin.Model, dofs: np.ndarray) -> None:
    """Every actuated dof needs an effort limit > 0, else its actuator can do nothing."""
    names = dof_names(model)
    for i in dofs.tolist():
        if not model.effortLimit[i] > 0:
            raise ConfigError(
                "robot.actuated_joints", str(names[i]),
                "joints whose URDF effort limit is > 0 (or set robot.effort_limit)",
            )  # fmt: skip


def state_version(q: torch.Tensor) -> int | None:
    """q's in-place version counter, for caches keyed on a state tensor; None for an inference
    tensor (the trainer's loop under ``torch.inference_mode``), which has none: there the key
    is q's identity alone (the loop never writes a state in place, it makes a new one)."""
    return None if q.is_inference() else q._version


class Robot:
    """Base class of robot plugins. Subclasses set ``config_class`` and implement the task
    (:meth:`build_model`, :meth:`initial_state`, :meth:`reward`, :meth:`failure`).

    Every other hook the framework calls is declared below with a default:
    :meth:`reinit_state`, :meth:`equilibrium`, :meth:`start_box`, :attr:`linearizable` and
    :meth:`linear_surrogate` (linearisation, LQR), :meth:`make_dynamics`, :meth:`observation`,
    :meth:`task_error`, :meth:`goal`, the task's commands (:meth:`command_box`), the sensors,
    :meth:`geometry_models` (animation) and the column names. Another task than balance is a
    subclass (:mod:`framework.tasks`).
    """

    config_class: type[RobotConfig] = RobotConfig
    task_classes: dict[str, type[Robot]] = {}
    """The robot's tasks other than balance (its own class): name → subclass, registered with
    :func:`framework.tasks.task`."""

    def __init__(self, cfg: RobotConfig):
        self.cfg = cfg
        self.model: pin.Model = self.build_model()
        check_masses(self.model)
        self.actuated_dofs: np.ndarray = actuated_dofs(self.model, cfg.actuated_joints)
        """Velocity indices [nu] the actuators drive (row i of S selects τ[actuated_dofs[i]])."""
        self.nu = len(self.actuated_dofs)
        if cfg.effort_limit is not None:
            self.model.effortLimit[self.actuated_dofs] = cfg.effort_limit
        check_efforts(self.model, self.actuated_dofs)

    def actuation(self) -> np.ndarray:
        """The selection matrix S [nu, nv]: u = S τ picks the actuated entries, τ = Sᵀu."""
        s = np.zeros((self.nu, self.model.nv))
        s[np.arange(self.nu), self.actuated_dofs] = 1.0
        return s

    def effort_bound(self) -> np.ndarray:
        """|u| bound [nu] of the actuators: the model's effort limit of the actuated dofs."""
        return np.asarray(self.model.effortLimit, dtype=np.float64)[self.actuated_dofs].copy()

    # --- to implement -------------------------------------------------------------
    def build_model(self) -> pin.Model:
        """The Pinocchio model (nq == nv)."""
        raise NotImplementedError

    def initial_state(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(q, v) ``[nq]``, ``[nv]`` at the start of the run."""
        raise NotImplementedError

    def reinit_state(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(q, v) a member is re-initialised to after a failure; defaults to the initial state."""
        return self.initial_state()

    def reward(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """Instantaneous reward ``[B]`` of the state reached."""
        raise NotImplementedError

    def failure(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """Bool ``[B]``: the state reached counts as a failure (the member is re-initialised)."""
        raise NotImplementedError

    # --- with defaults --------------------------------------------------------------
    def equilibrium(self) -> tuple:
        """(q, v) or (q, v, τ) the task balances at: where it is linearised, and the centre of
        the start box. Default: the neutral configuration at rest (τ: gravity compensation)."""
        return pin.neutral(self.model), np.zeros(self.model.nv)

    def geometry_models(self) -> tuple[pin.GeometryModel, pin.GeometryModel] | None:
        """(visual, collision) geometry for ``pinrl-animate``; None (the default): parse
        ``cfg.urdf``, its ``package://`` meshes looked up in :attr:`package_dirs`."""
        return None

    linearizable: bool = True
    """False if the contact-free model (ABA) does not describe the robot, e.g. a stepper with
    contacts: the linearisation, the LQR reference and ``learner=lqr`` are then refused."""

    def linear_surrogate(self) -> tuple[Robot, list[int]] | None:
        """For a robot that is not :attr:`linearizable`: (a robot whose ABA describes this one
        near its equilibrium, the indices of this robot's tangent state δx = (q ⊖ q_eq, v)
        [2 nv] that form the surrogate's state). LQR gains are then designed on the surrogate
        and act on those entries (e.g. ``leg_stand``: while its foot sticks flat, its leg moves as
        ``leg_balance``'s). None (the default): there is none."""
        return None

    def lqr_weights(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(Q [2 nv, 2 nv], R [nu, nu]) of the LQR reference's cost on (δx, δu); None (the
        default): Q = I, R = I."""
        return None

    def check_period(self, dt: float) -> None:
        """Raise :class:`framework.errors.ConfigError` if the control period ``dt`` (s) does not
        suit this robot (a contact step that does not divide it). Default: any period does."""

    def make_dynamics(self, batch_size: int, parallel_threshold: int = 64):
        """The stepper of B copies of this robot: :class:`framework.dynamics.Dynamics` (ABA and
        the integrators) by default. A robot with contacts returns its own object with the same
        ``step(q, v, tau, dt, integrator, substeps) -> (q', v')`` method."""
        return Dynamics(self.model, batch_size, parallel_threshold)

    plant_dynamics: bool = True
    """Whether ABA on each robot's own model (framework/plant_dynamics.py) steps this robot, so
    that its link inertias and joint friction may differ per robot (``robot.randomize``,
    ``eval.perturb``); False for a robot with its own stepper (a contact model)."""

    def for_plant(self, model: pin.Model) -> Robot:
        """This robot on a plant's ``model`` (its inertias changed), for the sensors the env
        reads on that plant: by default a shallow copy reading ``model``. A robot whose
        sensors keep the model's inertias elsewhere rebuilds them."""
        other = copy.copy(self)
        other.model = model
        return other

    package_dirs: list[str] | None = None
    """Folders searched for ``package://`` meshes of ``cfg.urdf``; None: the URDF's folder and
    the one above it."""

    def start_box(self) -> tuple[list[float], list[float]]:
        """(low, high) offsets (δq, δv) [2 nv] from :meth:`equilibrium` that a learned
        controller is evaluated from (and training starts may be drawn over); δq is a tangent
        vector (q = q_eq ⊕ δq), so a continuous joint's entry is an angle.

        Default: ±0.1 rad (or m) and ±0.5 rad/s (or m/s) on every dof.
        """
        nv = self.model.nv
        high = [0.1] * nv + [0.5] * nv
        return [-h for h in high], high

    def observation(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """The learner's state x ``[B, nq + nv]``; defaults to the concatenation (q, v)."""
        return torch.cat((q, v), dim=-1)

    def command_box(self) -> tuple[list[float], list[float]] | None:
        """(low, high) [k] of the task's command c, drawn anew at each start (a reach's target
        position: framework/commands.py); None (the default): the task has none. The
        controller observes (:meth:`observation`, c); a robot with commands takes
        ``command=`` [B, k] in :meth:`reward` and :meth:`task_error`, and gives
        :meth:`set_points`."""
        return None

    def command_names(self) -> list[str]:
        """Column names of the command c [k] (after the observation's); none by default."""
        return []

    def set_points(self, command: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(x* [N, nq + nv], u* [N, nu]): the state and command the task holds under each
        command [N, k], the model-based reference's set point (robots with commands only)."""
        raise NotImplementedError(f"{type(self).__name__} has no task commands")

    def goal(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor | None:
        """Bool ``[B]``: the state is in the task's goal region, which the evaluation asks a
        start to reach within :attr:`goal_seconds` and keep to the end; None (the balance
        task): a start is held if it does not fail."""
        return None

    episode_seconds: float | None = None
    """A time limit: every robot is re-initialised (a start of ``starts``) this long after its
    start, a truncation the learners bootstrap through (``("next", "truncated")``), not a failure;
    None (the balance task): a robot runs until it fails."""

    goal_seconds: float | None = None
    """The time (s) by which an evaluated start must be in the :meth:`goal` region for good."""

    wrapped_q: np.ndarray = np.zeros(0, dtype=np.int64)
    """Configuration indices of the angles that wrap (observed as cos, sin; a swing-up's)."""
    wrapped_v: np.ndarray = np.zeros(0, dtype=np.int64)
    """Their velocity (and start-box) indices."""

    task_tolerance: float | None = None
    """A member whose mean :meth:`task_error` over the last 5 s is at most this met the task."""

    def task_error(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor | None:
        """Distance ``[B]`` from the task's goal (e.g. the largest joint-angle error, rad), if the
        task has one; its mean over the last 5 s goes to summary.json. None: no such measure."""
        return None

    def sensor_names(self) -> list[str]:
        """Names of the robot's sensor outputs (e.g. CoM, ZMP); none by default."""
        return []

    def sensors(self, q: torch.Tensor, v: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
        """Sensor outputs ``[B, len(sensor_names())]`` of the state (q, v) under the torque τ.

        The env evaluates them at the start of each control period, with the (clipped) torque
        held over it; they land in the tensordict as ``sensors`` and in metrics.csv.
        """
        return torch.zeros(q.shape[0], 0, dtype=torch.float64)

    def take_sensor_acceleration(self) -> tuple | None:
        """(:func:`~framework.dynamics.aba_key` of (q, v, τ), a [B, nv]) of the ABA the last
        :meth:`sensors` call computed with ``pin.abaInParallel``, handed over once (then None),
        so that a stepper's first stage at the same (q, v, τ) reuses it; None by default."""
        return None

    def sensors_on_plants(self, q: torch.Tensor, v: torch.Tensor, a: np.ndarray,
                          inertias: RowInertias) -> torch.Tensor | None:  # fmt: skip
        """:meth:`sensors` of rows each on its own plant, in one call: ``a`` [B, nv] each row's
        ABA on its plant under the held τ (its friction included), ``inertias`` each row's links.
        None (the default): the env reads them plant by plant, on :meth:`for_plant`'s robots
        (the reference this is tested against)."""
        return None

    def sensor_failure(self, sensors: torch.Tensor) -> torch.Tensor:
        """Bool ``[B]``: the sensors make the transition a failure (e.g. the ZMP off the foot)."""
        return torch.zeros(sensors.shape[0], dtype=torch.bool)

    def state_names(self) -> list[str]:
        """Column names of the observation (q, v), for metrics.csv and figures: ``q_<joint>``
        (``q_<joint>_<k>`` per coordinate of a joint with nq > 1, e.g. cos and sin of a
        continuous joint), then ``v_<joint>`` per velocity dof."""
        model, names = self.model, []
        for j in range(1, model.njoints):
            n = model.joints[j].nq
            names += [model.names[j]] if n == 1 else [f"{model.names[j]}_{k}" for k in range(n)]
        return [f"q_{j}" for j in names] + [f"v_{j}" for j in dof_names(model).tolist()]

    def offset_names(self) -> list[str]:
        """Names of the start box's entries (δq, δv) [2 nv], for figures: the state's names
        (where nq = nv they are the same entries)."""
        return self.state_names()

    def action_names(self) -> list[str]:
        """Column names of the actuator commands u [nu]: ``u_<joint>`` (``u_<joint>_<k>`` for
        a joint with several dofs)."""
        return [f"u_{name}" for name in dof_names(self.model)[self.actuated_dofs].tolist()]


def make_robot(cfg: RobotConfig) -> Robot:
    """Instantiate the registered robot named ``cfg.name``, for its task ``cfg.task``."""
    return task_class(ROBOTS.get(cfg.name), cfg.task, cfg.name)(cfg)

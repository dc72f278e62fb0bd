"""The leg chain standing on its foot, re-rooted at the ground: the humanoid's inverted pendulum.

The seed paper named a simplified humanoid as its next target; this is it. The source robot's
stance foot is welded to the ground (the universe) and the kinematic tree is turned around:

    ground ─ joint 1 = ankle pitch ─ shank ─ joint 2 = knee ─ thigh ─ joint 3 = hip pitch ─ top

"top" lumps the rest of the robot (pelvis, torso, arms, head, the other leg, the hip's yaw and
roll links), frozen at the posture: its spatial inertia is the sum of the source's world-frame
body inertias oMi.act(Y_i) at the posture. Each new joint sits where the source's joint is at
the posture, with its axis reversed, so that q_new = q_source − q_posture: the re-rooted model at
q = 0 is the source at the posture, and a positive angle bends the joint the same way. The world
frame is the sole's: origin on the sole plane under the ankle, z along the sole's normal (up),
x forward. Upright (the equilibrium) is the posture with the ankle turned so that the whole
robot's CoM is above the ankle; it is unstable, like the paper's pendulum at x = 0.

Standing on one leg the CoM must be over the stance foot in y as well: half-sitting leaves
Talos's 8.5 cm to the side (between the feet). With ``one_leg_posture`` (the default) the frozen
posture first gets the hip and ankle roll of :func:`one_leg_posture` (Talos: hip roll −0.1422 rad,
ankle roll +0.1422 rad), which put the CoM over the sole in y at upright; the upright search
then runs as before (x). The frozen right leg moves with the pelvis: its sole ends 6.5 mm below
the ground plane, 7.9 cm to the side (no contact is modelled there).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pinocchio as pin
import torch

from framework.dynamics import MANY_THREADS_FROM, Dynamics, aba_key
from framework.errors import ConfigError
from framework.plant import RowInertias
from framework.robot import ROBOTS, Robot, RobotLoadError, state_version
from robots.ground_wrench import GroundWrench
from robots.leg_balance_config import LegBalanceConfig
from robots.leg_chain import (
    check_state,
    limit_failure,
    load_source,
    rows_any,
    source_geometry,
    vector,
)
from robots.leg_kinematics import ChainKinematics
from robots.one_leg import ROLL_AXIS_COS, one_leg_posture
from robots.reroot import joint_axis, reroot, reroot_geometry

BATCHED_FROM = 2
"""From this batch size on the sensors' ABA is one pin.abaInParallel call; below, pin.aba."""


def balance_reward(cfg: LegBalanceConfig, cos_tilt: np.ndarray, com_x: np.ndarray) -> torch.Tensor:
    """r = (1 − w)·r_tilt + w·r_com ∈ [0, 1] [B], each the pendulum's reward on its bound."""
    cos_f = math.cos(cfg.tilt_bound)
    r_tilt = np.clip((cos_tilt - cos_f) / (1.0 - cos_f), 0.0, 1.0)
    r_com = np.clip(1.0 - (com_x / cfg.com_bound) ** 2, 0.0, 1.0)
    w = cfg.reward_com_weight
    return torch.from_numpy((1.0 - w) * r_tilt + w * r_com)


@ROBOTS.register("leg_balance")
class LegBalance(Robot):
    """Balance upright on one foot; fails off the foot (ZMP), tilted, CoM off or at a joint limit.

    Reward r = (1 − w)·clip((cos θ − cos θ_f)/(1 − cos θ_f), 0, 1) + w·clip(1 − (x_c/x_cf)², 0, 1)
    with θ the top body's tilt from upright (the angle of R_upᵀR_top) and x_c the CoM's x from
    above the ankle: 1 upright, 0 at both bounds (the paper's pendulum reward on each).
    Sensors (at the start of each period, under the held τ): the whole robot's CoM x and z, the
    ZMP x on the ground and the ground's normal force; the ZMP off [heel, toe] or a normal force
    ≤ 0 (the foot lifts) is a failure.
    """

    config_class = LegBalanceConfig

    def __init__(self, cfg: LegBalanceConfig):
        super().__init__(cfg)
        heel, toe = vector(cfg.support, 2, "robot.support")
        if not heel < 0 < toe:
            raise ConfigError("robot.support", cfg.support, "[heel, toe] with heel < 0 < toe (m)")
        for name in ("tilt_bound", "com_bound"):
            if not (math.isfinite(getattr(cfg, name)) and getattr(cfg, name) > 0):
                raise ConfigError(f"robot.{name}", getattr(cfg, name), "a finite number > 0")
        if not 0 <= cfg.reward_com_weight <= 1:
            raise ConfigError(
                "robot.reward_com_weight", cfg.reward_com_weight, "a number in [0, 1]"
            )
        m = self.model
        self._data = m.createData()
        axes = [joint_axis(j) for j in m.joints[1:]]
        self.kinematics = ChainKinematics(m, axes, self.foot.mass, self.foot.lever)
        """The chain's batched CoM and placements (:class:`ChainKinematics`)."""
        self._cache: tuple | None = None  # (q, its version, its values, (cos tilt, CoM))
        self._start_cache: tuple | None = None  # (cos tilt, CoM) of the re-initial state × B
        self._masses = np.array([y.mass for y in m.inertias[1:]])
        self.q_up = self._upright()
        self._r_up = self._kinematics(self.q_up[None])[1][-1][0, :3, :3]
        n = m.nq
        off = vector(cfg.reinit_offset, 2 * n, "robot.reinit_offset")
        q0, v0 = self.q_up + off[:n], off[n:]
        check_state(m, "robot.reinit_offset", cfg.reinit_offset, q0, v0, cfg.limit_margin)
        self._reinit = np.concatenate((q0, v0))
        self.ground_wrench = GroundWrench(m, axes, self.kinematics.basis, self.foot)
        """The ground's wrench on the foot at (q, v, a) (:class:`GroundWrench`)."""
        self._pools: dict[int, pin.ModelPool] = {}  # threads → the chain's pool
        self._last_aba: tuple | None = None  # (key(q, v, τ), a) of the last batched sensors

    def for_plant(self, model: pin.Model) -> LegBalance:
        """This leg on a plant's ``model`` (framework/plant.py), for its sensors: the CoM and
        the ground's wrench from the plant's inertias, and their ABA (the failure and reward
        keep the nominal CoM: a bound on the joint angles)."""
        other = copy.copy(self)
        other.model, other._data = model, model.createData()
        axes = [joint_axis(j) for j in model.joints[1:]]
        other.kinematics = ChainKinematics(model, axes, self.foot.mass, self.foot.lever)
        other.ground_wrench = GroundWrench(model, axes, other.kinematics.basis, self.foot)
        other._pools, other._cache, other._start_cache, other._last_aba = {}, None, None, None
        return other

    def make_dynamics(self, batch_size: int, parallel_threshold: int = 64) -> Dynamics:
        """:class:`Dynamics`; parallel, one whose ABA at the sensors' last (q, v, τ) is theirs."""
        if batch_size < parallel_threshold:  # per member: nothing to reuse (see _SensedDynamics)
            return Dynamics(self.model, batch_size, parallel_threshold)
        return _SensedDynamics(self, batch_size, parallel_threshold)

    def build_model(self) -> pin.Model:
        """The stance leg re-rooted at the sole (see :func:`reroot`)."""
        self.source = load_source(self.cfg)
        self.one_leg = one_leg_posture(self.source, self.cfg) if self.cfg.one_leg_posture else None
        """The solved hip and ankle roll (None: one_leg_posture off), set in ``source.posture``."""
        if self.one_leg is not None:
            self.source.posture = self.one_leg.posture
        rerooted = reroot(self.source, self.cfg.sole_frame, self.cfg.ankle_height)
        self.foot, self.ground, self._rerooted = rerooted.foot, rerooted.ground, rerooted
        return rerooted.model

    def geometry_models(self) -> tuple[pin.GeometryModel, pin.GeometryModel]:
        """The source's meshes on the re-rooted chain, the foot on the ground (pinrl-animate)."""
        visual, collision = source_geometry(self.source)
        return tuple(reroot_geometry(self.source, self._rerooted, g) for g in (visual, collision))

    # --- kinematics, batched ----------------------------------------------------------------
    def _kinematics(self, q: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """(whole-robot CoM [B, 3], the joints' world placements [B, 4, 4] each) at q [B, n]."""
        return self.kinematics.frames(q)

    def _state_kinematics(self, q: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        """(cos tilt [B], CoM [B, 3]) at q; reused while q is the same, unmodified tensor.

        The env asks failure, reward and (next period) sensors about the same q. A loop's
        re-initialisation makes a new q from the last one, the failed rows at the re-initial
        state: then only those rows change, and they take the re-initial state's values
        (:meth:`_patched`).
        """
        cache = self._cache
        if cache is not None and cache[0] is q and cache[1] == state_version(q):
            return cache[3]
        qn = q.numpy()
        out = None if cache is None else self._patched(qn, cache[2], cache[3])
        if out is None:
            out = self._tilt_and_com(qn)
        self._cache = (q, state_version(q), qn.copy(), out)
        return out

    def _tilt_and_com(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(cos tilt [B], CoM [B, 3]) at q [B, n], computed."""
        return self.kinematics.cos_tilt_and_com(q, self._r_up)

    def _patched(self, q: np.ndarray, q_before: np.ndarray, before: tuple) -> tuple | None:
        """The results at ``before``'s state ``q_before`` with the rows where q differs taken
        from the re-initial state's, computed in a batch of the same size (so each row is the
        same arithmetic as in a batch at q: bit for bit, tested); None where q is not that."""
        if q.shape != q_before.shape:
            return None
        rows = np.flatnonzero(rows_any(q != q_before))  # NaN ≠ NaN: a changed row
        q0 = self._reinit[: q.shape[1]]
        if len(rows) > len(q) // 4 or not (q[rows] == q0).all():
            return None
        start = self._start_cache
        if start is None or len(start[0]) != len(q):
            start = self._start_cache = self._tilt_and_com(np.tile(q0, (len(q), 1)))
        cos_tilt, com = before[0].copy(), before[1].copy()
        cos_tilt[rows], com[rows] = start[0][rows], start[1][rows]
        return cos_tilt, com

    def _ankle(self) -> list[int]:
        """Indices into q of the ankle's pitch joint (the first from the ground whose axis is
        within 30° of y at q = 0) and, if one is kept, its roll joint (of x), in that order."""
        m, data = self.model, self._data
        pin.forwardKinematics(m, data, np.zeros(m.nq))
        found: dict[int, int] = {}
        for j in range(1, m.njoints):
            axis = data.oMi[j].rotation @ joint_axis(m.joints[j])
            for world in (1, 0):  # y: pitch, x: roll
                if world not in found and abs(axis[world]) >= ROLL_AXIS_COS:
                    found[world] = m.joints[j].idx_q
        if 1 not in found:
            raise RobotLoadError("robot.joints: no ankle pitch joint (axis along y) is kept")
        return [found[1], *([found[0]] if 0 in found else [])]

    def _upright(self) -> np.ndarray:
        """The posture with the ankle turned so that the whole robot's CoM is above the ankle:
        Newton on its x by the ankle pitch and, where an ankle roll is kept, its y by that."""
        m, data = self.model, self._data
        q = np.zeros(m.nq)
        moving = self._masses.sum()
        turn = self._ankle()
        axes = list(range(len(turn)))  # CoM x (and y)
        for _ in range(30):  # Newton on M·(x_com, y_com)(q_ankle) = 0
            com = pin.centerOfMass(m, data, q)
            if len(turn) == 1:
                slope = moving * pin.jacobianCenterOfMass(m, data, q)[0, turn[0]]
                step = np.array([(moving * com[0] + self.foot.mass * self.foot.lever[0]) / slope])
            else:
                jac = moving * pin.jacobianCenterOfMass(m, data, q)[np.ix_(axes, turn)]
                residual = moving * com[axes] + self.foot.mass * self.foot.lever[axes]
                step = np.linalg.solve(jac, residual)
            q[turn] -= step
            if np.abs(step).max() < 1e-14:
                break
        com = self._kinematics(q[None])[0][0]
        if (
            np.abs(com[axes]).max() > 1e-10
            or limit_failure(m, q[None], q[None] * 0, self.cfg.limit_margin)[0]
        ):
            raise RobotLoadError(
                f"robot.joints: no upright posture of {self.source.name} puts the CoM above the "
                f"ankle within the joint limits (CoM x {com[0]:.3g} m, ankle {q[turn[0]]:.3g} rad)"
            )
        return q

    def equilibrium(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_up, 0, τ_up), τ_up = RNEA(q_up, 0, 0): the torques holding upright."""
        v = np.zeros(self.model.nv)
        tau = pin.rnea(self.model, self._data, self.q_up, v, v).copy()
        return self.q_up.copy(), v, tau

    def start_box(self) -> tuple[list[float], list[float]]:
        """±0.03 rad and ±0.2 rad/s on every joint around upright: the ZMP bound makes the
        balanced region narrow (the LQR holds 80 % of these starts, 39 % of ±0.1, ±0.5)."""
        nv = self.model.nv
        high = [0.03] * nv + [0.2] * nv
        return [-h for h in high], high

    def initial_state(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Upright plus ``reinit_offset`` (the paper starts where it re-initialises)."""
        x = torch.tensor(self._reinit, dtype=torch.float64)
        return x[: self.model.nq].clone(), x[self.model.nq :].clone()

    # --- task ---------------------------------------------------------------------------------
    def reward(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """r = (1 − w)·r_tilt + w·r_com ∈ [0, 1], each the pendulum's reward on its bound."""
        cos_tilt, com = self._state_kinematics(q)
        return balance_reward(self.cfg, cos_tilt, com[:, 0])

    def failure(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """Tilt ≥ tilt_bound, |CoM x| ≥ com_bound, or a source joint limit exceeded."""
        cfg = self.cfg
        cos_tilt, com = self._state_kinematics(q)
        com_x = com[:, 0]
        failed = (cos_tilt <= math.cos(cfg.tilt_bound)) | (np.abs(com_x) >= cfg.com_bound)
        failed |= limit_failure(self.model, q.numpy(), v.numpy(), cfg.limit_margin)
        return torch.from_numpy(failed)

    # --- sensors ------------------------------------------------------------------------------
    def sensor_names(self) -> list[str]:
        """Whole-robot CoM x, z and ZMP x (m, world frame); the ground normal force (N)."""
        return ["com_x", "com_z", "zmp_x", "grf_z"]

    def sensors(self, q: torch.Tensor, v: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
        """CoM, and the ZMP of the ground's wrench on the foot under τ.

        a = ABA(q, v, τ) on the welded chain; the ground's wrench (f, n) on the foot, in the
        world, about the origin, the foot's weight included, is the bodies' momentum rate less
        their weight (:class:`GroundWrench`: RNEA's forward pass from the foot at rest). On the
        plane z = 0 the moment about (p_x, 0, 0) has no y part where n_y + p_x f_z = 0: ZMP x =
        −n_y / f_z. The motor rotors' own momentum (armature / gear ratio) is neglected, and with
        armature I_a the ankle passes τ₁ − I_a q̈₁ about its axis.
        """
        _, com = self._state_kinematics(q)
        return _sensor_outputs(com, self._ground_wrench(q.numpy(), v.numpy(), tau.numpy()))

    def sensors_on_plants(self, q: torch.Tensor, v: torch.Tensor, a: np.ndarray,
                          inertias: RowInertias) -> torch.Tensor | None:  # fmt: skip
        """:meth:`sensors` of rows each on its own plant, one C call each for the CoM and the
        wrench with each row's links (its ABA ``a`` given); None where the C is not built."""
        if not (self.kinematics.compiled and self.ground_wrench.compiled):
            return None
        qn, vn = (np.ascontiguousarray(x.numpy()) for x in (q, v))
        levers, mass = self.kinematics.row_levers(inertias.mass, inertias.lever)
        com = self.kinematics.chain(qn, None, levers, mass)[0]
        bodies = GroundWrench.row_bodies(inertias.mass, inertias.lever, inertias.inertia)
        return _sensor_outputs(com, self.ground_wrench(qn, vn, a, bodies=bodies))

    def _ground_wrench(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """(f, n) [B, 6] of the ground on the foot (world frame, n about the origin) under τ.

        Batched, keeps (key(q, v, τ), a) for the dynamics' next ABA (:class:`_SensedDynamics`).
        """
        model = self.model
        q, v, tau = (np.ascontiguousarray(x, dtype=np.float64) for x in (q, v, tau))
        b = q.shape[0]
        batched = b >= BATCHED_FROM
        threads = 1
        if not batched:
            a = np.empty((b, model.nv))
            for i in range(b):
                a[i] = pin.aba(model, self._data, q[i], v[i], tau[i])
        else:
            threads_now = torch.get_num_threads()
            threads = max(1, threads_now) if b >= MANY_THREADS_FROM else 1  # as Dynamics
            if threads not in self._pools:
                self._pools[threads] = pin.ModelPool(model, threads)
            a = np.empty((b, model.nv))
            # Pinocchio's parallel calls write only into Fortran-ordered (n, B): [B, n] C arrays .T
            pin.abaInParallel(threads, self._pools[threads], q.T, v.T, tau.T, a.T)
        wrench = self.ground_wrench(q, v, a, threads)
        if batched:
            torch.set_num_threads(threads_now)  # Pinocchio's OpenMP shares torch's libgomp
        self._last_aba = (aba_key(q, v, tau), a) if batched else None  # abaInParallel's only
        return wrench

    def take_sensor_acceleration(self) -> tuple | None:
        """(aba_key(q, v, τ), a) of the last batched sensors call's ABA, once."""
        memo, self._last_aba = self._last_aba, None
        return memo

    def sensor_failure(self, sensors: torch.Tensor) -> torch.Tensor:
        """The ZMP off the foot's [heel, toe] or the foot lifting (normal force ≤ 0)."""
        heel, toe = self.cfg.support
        zmp, normal = sensors.numpy()[:, 2], sensors.numpy()[:, 3]  # numpy: a fraction of torch's
        return torch.from_numpy((zmp < heel) | (zmp > toe) | ~(normal > 0))

    def state_names(self) -> list[str]:
        """q_<label> then v_<label>, model order: ankle, knee, hip."""
        labels = self.source.labels[::-1]
        return [f"q_{x}" for x in labels] + [f"v_{x}" for x in labels]

    def action_names(self) -> list[str]:
        """u_<label>: the joint torques, ankle first."""
        return [f"u_{x}" for x in self.source.labels[::-1]]


def _sensor_outputs(com: np.ndarray, wrench: np.ndarray) -> torch.Tensor:
    """(CoM x, CoM z, ZMP x = −n_y / f_z, f_z) [B, 4] of the CoM and the ground's wrench."""
    force_z, moment_y = wrench[:, 2], wrench[:, 4]
    return torch.from_numpy(np.stack((com[:, 0], com[:, 2], -moment_y / force_z, force_z), -1))


class _SensedDynamics(Dynamics):
    """:class:`Dynamics` of a :class:`LegBalance` whose ABA, asked at exactly the (q, v, τ) of the
    robot's last sensors call, returns the acceleration those computed: the env reads the sensors
    at the start of each period under the held τ, and the integrator's first stage is that ABA.

    Only where both ran pin.abaInParallel (batched sensors, a parallel stepper), so the result
    is the same bit for bit: pin.aba, per member, runs Pinocchio's LOCAL-convention ABA and
    abaInParallel its WORLD one (equal up to rounding).
    """

    def __init__(self, robot: LegBalance, batch_size: int, parallel_threshold: int = 64):
        super().__init__(robot.model, batch_size, parallel_threshold)
        self._robot = robot

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """ABA ``[B, nv]``; the sensors' result where (q, v, τ) equal theirs (used once)."""
        memo = self._robot.take_sensor_acceleration()
        if memo is not None and self.parallel and memo[0] == aba_key(q, v, tau):
            return memo[1]
        return super().acceleration(q, v, tau)

"""Point contacts with flat ground z = 0: Coulomb friction, unilateral normal impulses.

Velocity-level (semi-implicit) time stepping, the scheme of Simple and MuJoCo, solved by
Pinocchio 4.1's constraint solvers (``pin.ADMMConstraintSolver`` by default, PGS as an option).
Per sub-step h, for each robot:

    v_free = v + h·M⁻¹(τ − C(q, v)v − g(q))          (= v + h·ABA(q, v, τ))
    G = J M⁻¹ Jᵀ                                      (Delassus, 3n × 3n, 3 rows per contact)
    g = J v_free + drift                              (the contact velocities without contact)
    λ ∈ K_μ,  σ = Gλ + g,  λ ⊥ σ + μ‖σ_t‖e_n ∈ K_μ*   (Coulomb NCP, De Saxcé; λ an impulse)
    v' = v_free + M⁻¹Jᵀλ,  q' = q ⊕ h v'

Each 3-block of λ and σ is (t_x, t_y, n) in the world's axes: the normal is last. The solver
reads no position error, so the drift term carries it: a corner above the ground by d > 0
adds d/h (it is touched only if it would reach the ground within the step), one d < 0 below it
adds β·d/h (Baumgarte: push out a fraction β per step).

Pinocchio has no batched constraint solver: the Python loop makes one solver call per robot per
sub-step; the kinematics and M, C v + g, J are per robot too, the rest is batched numpy.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import torch

from framework.configuration import ConfigurationSpace
from framework.errors import ConfigError

SOLVERS = ("admm", "pgs")
_LEVI_CIVITA = np.zeros((3, 3, 3))  # (a × b)_i = ε_ijk a_j b_k
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _LEVI_CIVITA[_i, _j, _k], _LEVI_CIVITA[_i, _k, _j] = 1.0, -1.0


def contact_points(model: pin.Model, frames: list[str], field: str) -> list[tuple[int, pin.SE3]]:
    """(parent joint id, placement in that joint) of each named frame: a point contact each.

    Raises ConfigError naming ``field`` and listing the model's frames for an unknown name.
    """
    known = [f.name for f in model.frames]
    if not frames:
        raise ConfigError(field, list(frames), f"one or more frames of {known}")
    points = []
    for name in frames:
        if not model.existFrame(name):
            raise ConfigError(field, name, f"frames of the model: {known}")
        frame = model.frames[model.getFrameId(name)]
        points.append((frame.parentJoint, frame.placement))
    return points


class FirstStep:
    """The last first sub-step of a period, (q, v, τ, h) → its result, shared by a robot's
    steppers: the sensors' probe makes the very step the env's stepper then makes (from the
    same state under the same τ, cold), so the second one is looked up, not solved again."""

    def __init__(self):
        self._key: tuple | None = None
        self._value: tuple | None = None

    def get(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, h: float) -> tuple | None:
        """The stored result if (q, v, τ, h) are the stored inputs (by value), else None."""
        key = self._key
        if key is None or key[3] != h or key[0].shape != q.shape:
            return None
        same = all(np.array_equal(a, b) for a, b in zip(key[:3], (q, v, tau), strict=True))
        return self._value if same else None

    def put(self, q, v, tau, h, value: tuple) -> None:
        """Store the result ``value`` of the first sub-step from (q, v, τ, h)."""
        self._key = (q.copy(), v.copy(), np.array(tau, copy=True), h)
        self._value = value


class ContactDynamics:
    """The stepper of B robots touching the ground z = 0 at point contacts (see module doc).

    Same ``step`` as :class:`framework.dynamics.Dynamics`, for the env and the closed loop.
    The ``integrator`` argument is ignored: contact stepping is always semi-implicit Euler at
    the velocity level (RK4 needs smooth dynamics, and an impact is not).
    PGS needs both tangent directions of every contact to move (its block step divides by the
    smaller tangent entry of G): it fails on planar models such as leg_stand's, whose y rows
    of J are zero; ADMM solves those.

    Args:
        model: the Pinocchio model; the contacts' bodies must be able to move against the ground.
        frames: model frames at the contact points (e.g. the sole's corners).
        batch_size: B, the number of robots (``step`` also takes fewer rows, e.g. live ones).
        friction: Coulomb coefficient μ > 0 of every contact.
        max_step: if set, each env sub-step is split further into steps of at most this (s).
        solver: ``"admm"`` (``pin.ADMMConstraintSolver``) or ``"pgs"`` (projected Gauss–Seidel).
        tolerance: the solvers' absolute and relative feasibility and complementarity tolerance.
        max_iterations: solver iterations per sub-step.
        baumgarte: β, the fraction of a penetration pushed out per sub-step.
        fields: config field names of ``frames`` and ``friction``, for the errors.
        memo: a :class:`FirstStep` shared with the robot's other steppers, or None.
    """

    def __init__(
        self,
        model: pin.Model,
        frames: list[str],
        batch_size: int,
        friction: float,
        max_step: float | None = None,
        solver: str = "admm",
        tolerance: float = 1e-10,
        max_iterations: int = 200,
        baumgarte: float = 0.2,
        fields: tuple[str, str] = ("robot.contact_frames", "robot.friction"),
        memo: FirstStep | None = None,
    ):
        if not (isinstance(friction, float | int) and math.isfinite(friction) and friction > 0):
            raise ConfigError(fields[1], friction, "a finite friction coefficient μ > 0")
        if solver not in SOLVERS:
            raise ValueError(f"solver={solver!r}; allowed: {', '.join(SOLVERS)}")
        self.model, self.data = model, model.createData()
        self.space = ConfigurationSpace(model)
        self.batch_size, self.parallel = batch_size, False  # no batched solver (module doc)
        self.max_step, self.baumgarte, self.memo = max_step, baumgarte, memo
        self.tolerance, self.max_iterations = tolerance, max_iterations
        self.points = contact_points(model, frames, fields[0])
        self.n_contacts = n = len(self.points)
        self._by_joint: dict[int, tuple[list[int], np.ndarray]] = {}
        """Joint → (its contacts' indices, their points [3, k] in the joint's frame)."""
        for j in sorted({j for j, _ in self.points}):
            k = [i for i, (joint, _) in enumerate(self.points) if joint == j]
            self._by_joint[j] = (k, np.array([self.points[i][1].translation for i in k]).T)
        self.constraints = pin.StdVec_ConstraintModel()
        for joint, placement in self.points:  # c1 = the world frame: σ_n = the corner's ż
            contact = pin.PointContactConstraintModel(
                model, 0, pin.SE3.Identity(), joint, placement
            )
            contact.setFriction(float(friction))
            self.constraints.append(contact)
        self.constraint_datas = pin.StdVec_ConstraintData()
        for c in self.constraints:
            self.constraint_datas.append(c.createData())
        if solver == "admm":
            self.solver = pin.ADMMConstraintSolver(3 * n)
            self.settings, self.result = pin.ADMMSolverSettings(), pin.ADMMSolverResult()
        else:
            self.solver = pin.PGSConstraintSolver(3 * n)
            self.settings, self.result = pin.PGSSolverSettings(), pin.PGSSolverResult()
            self.settings.over_relaxation = 0.7  # ω = 1 oscillates on a corner's 2×2 block
        s = self.settings
        s.max_iterations = max_iterations
        s.absolute_feasibility_tol = s.relative_feasibility_tol = tolerance
        s.absolute_complementarity_tol = s.relative_complementarity_tol = tolerance
        self.last_forces = np.zeros((batch_size, n, 3))
        """Mean contact force over the last period [B, n, 3] (N, world axes, normal last)."""
        self.in_contact = np.zeros((batch_size, n), dtype=bool)
        """Contacts with a normal impulse > 0 in the last sub-step [B, n]."""
        self.heights = np.zeros((batch_size, n))
        """Height of each contact point above the ground at the last sub-step's start [B, n]."""
        self.iterations = np.zeros(batch_size, dtype=np.int64)
        """Solver iterations of the last sub-step per robot [B]."""
        self.converged = np.ones(batch_size, dtype=bool)
        """Whether each robot's last solve met the tolerance within ``max_iterations`` [B]."""
        self.unconverged = np.zeros(batch_size, dtype=np.int64)
        """Solves per robot row that did not converge, since :meth:`take_unconverged` [B]."""

    def step(
        self,
        q: torch.Tensor,
        v: torch.Tensor,
        tau: np.ndarray,
        dt: float,
        integrator: str = "euler",
        substeps: int = 1,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Advance (q, v) [rows ≤ B] by ``dt`` with τ [rows, nv] held, in ``substeps`` steps (each
        split further to at most ``max_step``); ``integrator`` is ignored (class doc)."""
        qn, vn = np.array(q.numpy(), dtype=np.float64), np.array(v.numpy(), dtype=np.float64)
        tau = np.asarray(tau, dtype=np.float64)
        steps, h = substeps, dt / substeps
        if self.max_step is not None:
            k = max(1, math.ceil(h / self.max_step - 1e-9))
            # a max_step that divides the sub-step is the step itself (the sensors' probe's)
            steps, h = steps * k, self.max_step if abs(k * self.max_step - h) <= 1e-9 * h else h / k
        impulse = np.zeros((len(qn), self.n_contacts, 3))
        for k in range(steps):
            qn, vn, lam = self.substep(qn, vn, tau, h, first=k == 0)
            impulse += lam
        self.last_forces = impulse / dt  # f = Σλ / dt: the period's mean force
        return torch.from_numpy(qn), torch.from_numpy(vn)

    def terms(self, q: np.ndarray, v: np.ndarray):
        """(M [rows, nv, nv], C(q, v)v + g(q) [rows, nv], J [rows, 3n, nv], heights [rows, n]).

        J's 3-block k is the world velocity of contact point k, v_o + ω × r with r = R_j p_k:
        J_k = J_lin − [r]× J_ang (the joint's Jacobian at its origin, world axes), which is
        ``pin.getConstraintsJacobian`` with c1 = the world frame, without its per-contact calc.
        """
        model, data, world = self.model, self.data, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        rows, nv, n = len(q), model.nv, self.n_contacts
        mass, bias = np.empty((rows, nv, nv)), np.empty((rows, nv))
        joints = {j: (np.empty((rows, 6, nv)), np.empty((rows, 3, 3)), np.empty((rows, 3)))
                  for j in self._by_joint}  # fmt: skip
        for i in range(rows):
            pin.forwardKinematics(model, data, q[i], v[i])
            pin.computeJointJacobians(model, data, q[i])
            mass[i] = pin.crba(model, data, q[i])
            bias[i] = pin.nonLinearEffects(model, data, q[i], v[i])  # C(q, v)v + g(q)
            for j, (jj, rot, origin) in joints.items():
                jj[i] = pin.getJointJacobian(model, data, j, world)
                rot[i], origin[i] = data.oMi[j].rotation, data.oMi[j].translation
        mass = np.triu(mass) + np.triu(mass, 1).transpose(0, 2, 1)  # CRBA fills the upper half
        jac, heights = np.empty((rows, n, 3, nv)), np.empty((rows, n))
        for j, (jj, rot, origin) in joints.items():
            k, points = self._by_joint[j]
            r = (rot @ points).transpose(0, 2, 1)  # [rows, k, 3]: R_j p_k
            cross = np.einsum("ijk,bnj,bkv->bniv", _LEVI_CIVITA, r, jj[:, 3:])  # r × J_ang
            jac[:, k] = jj[:, None, :3] - cross  # J_lin − [r]× J_ang
            heights[:, k] = origin[:, None, 2] + r[..., 2]
        return mass, bias, jac.reshape(rows, 3 * n, nv), heights

    def motion(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, h: float):
        """(v_free [rows, nv], J [rows, 3n, nv], M⁻¹Jᵀ [rows, nv, 3n], heights [rows, n]) of one
        step of length h from Pinocchio's terms (:meth:`terms`), robot by robot."""
        mass, bias, jac, gap = self.terms(q, v)
        m_inv = np.linalg.inv(mass)
        v_free = v + h * np.einsum("bij,bj->bi", m_inv, tau - bias)  # v + h·ABA(q, v, τ)
        return v_free, jac, m_inv @ jac.transpose(0, 2, 1), gap

    def solve(self, jac: np.ndarray, m_inv_jt: np.ndarray, g: np.ndarray) -> np.ndarray:
        """λ [rows, 3n] of each robot's Coulomb NCP (G = J M⁻¹Jᵀ, g), one Pinocchio solve per
        robot, cold; sets :attr:`iterations` and :attr:`converged`."""
        cms, cds, res = self.constraints, self.constraint_datas, self.result
        delassus = jac @ m_inv_jt  # G = J M⁻¹ Jᵀ
        rows = len(g)
        lam = np.empty((rows, 3 * self.n_contacts))
        self.iterations = np.empty(rows, dtype=np.int64)
        self.converged = np.empty(rows, dtype=bool)
        for i in range(rows):  # one solve per robot: Pinocchio has no batched solver
            self.solver.solve(pin.DelassusOperatorDense(delassus[i]), g[i], cms, cds,
                              self.settings, res)  # fmt: skip
            lam[i] = res.retrieveConstraintImpulses()
            self.iterations[i], self.converged[i] = res.iterations, res.converged
        return lam

    def take_unconverged(self) -> np.ndarray:
        """Each row's solves that missed the tolerance since the last call [rows]; resets them."""
        out, self.unconverged = self.unconverged, np.zeros_like(self.unconverged)
        return out

    def _count(self, missed: np.ndarray) -> None:
        """Add each row's unconverged solve to :attr:`unconverged` (grown to the rows)."""
        if len(missed) > len(self.unconverged):
            self.unconverged = np.pad(self.unconverged, (0, len(missed) - len(self.unconverged)))
        self.unconverged[: len(missed)] += missed

    def substep(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, h: float,
                first: bool = True):  # fmt: skip
        """One velocity-level step of length h: (q', v', λ [rows, n, 3] the impulses, N·s);
        ``first``, a period's first step, is the one the robot's steppers share (:attr:`memo`)."""
        if first and self.memo is not None and (hit := self.memo.get(q, v, tau, h)) is not None:
            q_next, v_next, lam, self.iterations, self.converged, gap, contact = hit
            self.heights, self.in_contact = gap, contact
            self._count(~self.converged)
            return q_next.copy(), v_next.copy(), lam.copy()
        v_free, jac, m_inv_jt, gap = self.motion(q, v, tau, h)
        g = np.einsum("bij,bj->bi", jac, v_free)  # J v_free: contact velocities, no contact
        beta = np.where(gap > 0, 1.0, self.baumgarte)
        g[:, 2::3] += beta * gap / h  # drift: speculative above, Baumgarte below the ground
        lam = self.solve(jac, m_inv_jt, g)
        self._count(~self.converged)
        v_next = v_free + np.einsum("bij,bj->bi", m_inv_jt, lam)  # v' = v_free + M⁻¹Jᵀλ
        lam = lam.reshape(len(g), self.n_contacts, 3)
        self.heights, self.in_contact = gap, lam[..., 2] > 0
        q_next = self.space.integrate(q, h * v_next)  # q' = q ⊕ h v'
        if first and self.memo is not None:
            self.memo.put(q, v, tau, h, (q_next.copy(), v_next.copy(), lam.copy(), self.iterations,
                                         self.converged, gap, self.in_contact))  # fmt: skip
        return q_next, v_next, lam

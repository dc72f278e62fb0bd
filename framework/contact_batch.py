"""The contact step of a whole batch at once: robots standing on a floating base.

:class:`framework.contact.ContactDynamics` makes one Pinocchio solve (and one set of kinematics
calls) per robot per step. Here the same step (its module doc: v_free, G = J M⁻¹Jᵀ, the
Coulomb NCP, v' = v_free + M⁻¹Jᵀλ) is made for every robot in four calls:

    v_free = v + h·ABA(q, v, τ)                         pin.abaInParallel, B robots
    M⁻¹[:, b] = ABA₀(q, 0, e_b), b the base's dofs      pin.abaInParallel, B·n_b robots, g = 0
    J = [A(q_b) 0]                                      the base's pose, numpy (below)
    λ = the NCP's solution                              framework/_contact_admm.c, B problems

It applies where every contact point is on the body of the floating base: then a contact's
velocity depends on the base's velocity only, J_k v = A_k(q_b) v_b, with

    free flyer (q_b = (p, quat), v_b = (v, ω) local):  A_k = R [I  −[c_k]×]
    planar x-z (foot_x, foot_z, foot_pitch = θ):       A_k = [[1, 0, r_z], [0, 0, 0], [0, 1, −r_x]]

for the point c_k in the base's frame and r = R c_k (R the base's rotation), and G needs only
M⁻¹'s base columns. The solver is ADMM, solving the problem Pinocchio's ADMMConstraintSolver
solves (tested against it to the tolerance), each robot's on its own and from a cold start, so
a step depends on (q, v, τ) alone: B = 1 and B = 1024 agree robot for robot, and a resumed
run repeats the same bits.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from framework.contact import ContactDynamics
from framework.dynamics import Dynamics

try:  # the batched ADMM in C (optional: built where pip had a C compiler)
    from framework import _contact_admm
except ImportError:  # pragma: no cover - an install without a compiler
    _contact_admm = None

CONTACT_SOLVERS = ("batched", "pinocchio")
"""The contact steppers :func:`contact_dynamics` makes."""
BASES = {
    "free_flyer": ("JointModelFreeFlyer",),
    "planar_xz": ("JointModelPX", "JointModelPZ", "JointModelRY"),
}
"""The floating bases the batched step knows: their joints from the world, in model order."""


def floating_base(model: pin.Model, joints: set[int]) -> str | None:
    """The name in :data:`BASES` of ``model``'s floating base if every contact joint in
    ``joints`` is its last joint (the base's body), else None."""
    for name, kinds in BASES.items():
        n = len(kinds)
        if model.njoints <= n or joints != {n}:
            continue
        chain = [model.joints[j].shortname() for j in range(1, n + 1)]
        parents = [model.parents[j] for j in range(1, n + 1)]
        placed = all(model.jointPlacements[j].isIdentity() for j in range(1, n + 1))
        if chain == list(kinds) and parents == list(range(n)) and placed:
            return name
    return None


def rotations(base: str, qb: np.ndarray) -> np.ndarray:
    """The base's rotation R [rows, 3, 3] in the world from its configuration q_b."""
    rows = len(qb)
    if base == "planar_xz":  # R_y(θ)
        cos, sin = np.cos(qb[:, 2]), np.sin(qb[:, 2])
        rot = np.zeros((rows, 3, 3))
        rot[:, 0, 0], rot[:, 0, 2], rot[:, 1, 1] = cos, sin, 1.0
        rot[:, 2, 0], rot[:, 2, 2] = -sin, cos
        return rot
    x, y, z, w = qb[:, 3], qb[:, 4], qb[:, 5], qb[:, 6]  # Pinocchio's (x, y, z, w), unit
    return np.stack(
        (
            np.stack((1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)), -1),
            np.stack((2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)), -1),
            np.stack((2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)), -1),
        ),
        axis=1,
    )


class BatchedContactDynamics(ContactDynamics):
    """:class:`framework.contact.ContactDynamics` for robots whose contacts are all on their
    floating base's body, stepped for the whole batch in four calls (module doc).

    Same arguments (``solver`` must be ``"admm"``). Raises ValueError for contacts elsewhere
    or where the C solver is not built; :func:`contact_dynamics` picks the class.
    """

    def __init__(self, model: pin.Model, frames: list[str], batch_size: int, friction: float,
                 **kwargs):  # fmt: skip
        if kwargs.get("solver", "admm") != "admm":
            raise ValueError("the batched contact step solves by ADMM only")
        super().__init__(model, frames, batch_size, friction, **kwargs)
        if _contact_admm is None:
            raise ValueError("the batched contact solver is not built (no C compiler)")
        self.base = floating_base(model, {j for j, _ in self.points})
        if self.base is None:
            raise ValueError(f"contacts not all on a floating base's body ({', '.join(BASES)})")
        self.n_base = 6 if self.base == "free_flyer" else 3
        self.parallel = True
        self.corners = np.array([p.translation for _, p in self.points])  # [n, 3], base frame
        self.mu = np.full(self.n_contacts, float(friction))
        free = model.copy()
        free.gravity = pin.Motion.Zero()  # ABA₀(q, 0, τ) = M⁻¹τ
        self.aba = Dynamics(model, batch_size, parallel_threshold=1)  # pin.abaInParallel
        self.aba_free = Dynamics(free, batch_size, parallel_threshold=1)
        self.pool, self.num_threads = self.aba.pool, self.aba.num_threads  # raw ABA (pinrl-bench)

    def motion(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, h: float):
        """As :meth:`ContactDynamics.motion`, for the batch in two ABA calls and numpy."""
        rows, nv, nb, n = len(q), self.model.nv, self.n_base, self.n_contacts
        v_free = v + h * self.aba.acceleration(q, v, tau)
        unit = np.zeros((rows * nb, nv))
        unit[np.arange(rows * nb), np.tile(np.arange(nb), rows)] = 1.0
        cols = self.aba_free.acceleration(np.repeat(q, nb, axis=0), np.zeros((rows * nb, nv)), unit)
        m_inv_base = cols.reshape(rows, nb, nv).transpose(0, 2, 1)  # M⁻¹[:, b] [rows, nv, nb]
        rot = rotations(self.base, q)
        r = np.einsum("bij,nj->bni", rot, self.corners)  # R c_k [rows, n, 3]
        a = np.zeros((rows, n, 3, nb))
        if self.base == "planar_xz":  # on (ẋ, ż, θ̇): ω × r = θ̇ (r_z, 0, −r_x)
            a[:, :, 0, 0], a[:, :, 0, 2] = 1.0, r[..., 2]
            a[:, :, 2, 1], a[:, :, 2, 2] = 1.0, -r[..., 0]
        else:  # R (v + ω × c) = R v − R [c]× ω
            a[..., :3] = rot[:, None]
            cross = np.zeros((n, 3, 3))  # [c]×
            c = self.corners
            cross[:, 0, 1], cross[:, 0, 2], cross[:, 1, 2] = -c[:, 2], c[:, 1], -c[:, 0]
            cross -= cross.transpose(0, 2, 1)
            a[..., 3:] = -np.einsum("bij,njk->bnik", rot, cross)
        a = a.reshape(rows, 3 * n, nb)
        jac = np.zeros((rows, 3 * n, nv))
        jac[..., :nb] = a
        heights = q[:, None, 2 if self.base == "free_flyer" else 1] + r[..., 2]
        w = m_inv_base[:, :nb]  # W = M⁻¹'s base block: G = A W Aᵀ
        self._factors = (a, 0.5 * (w + w.transpose(0, 2, 1)))
        return v_free, jac, m_inv_base @ a.transpose(0, 2, 1), heights

    def solve(self, jac: np.ndarray, m_inv_jt: np.ndarray, g: np.ndarray) -> np.ndarray:
        """λ [rows, 3n]: the batch's problems (G = A W Aᵀ from :meth:`motion`) in one C call,
        each from a cold start (λ = 0: a warm start from another step's solution can lead the
        De Saxcé iteration astray; measured, 7 of 222 tipping-foot problems)."""
        rows, m = g.shape
        lam, dual, rho = np.zeros((rows, m)), np.zeros((rows, m)), np.zeros(rows)
        iterations, residual = np.empty(rows), np.empty(rows)
        a, w = self._factors
        _contact_admm.admm(np.ascontiguousarray(a), np.ascontiguousarray(w),
                           np.ascontiguousarray(g), self.mu, lam, dual, rho, iterations, residual,
                           self.tolerance, self.max_iterations)  # fmt: skip
        self.iterations = iterations.astype(np.int64)
        self.converged = residual <= self.tolerance
        return lam


def contact_dynamics(model: pin.Model, frames: list[str], batch_size: int, friction: float,
                     solver: str = "batched", **kwargs) -> ContactDynamics:  # fmt: skip
    """The contact stepper: ``"batched"`` (:class:`BatchedContactDynamics`, where its C solver
    is built and the contacts are on a floating base; else Pinocchio's per robot), or
    ``"pinocchio"`` (:class:`framework.contact.ContactDynamics`, ADMM robot by robot)."""
    joints = {model.frames[model.getFrameId(f)].parentJoint for f in frames if model.existFrame(f)}
    if solver == "batched" and _contact_admm is not None and floating_base(model, joints):
        return BatchedContactDynamics(model, frames, batch_size, friction, **kwargs)
    return ContactDynamics(model, frames, batch_size, friction, **kwargs)

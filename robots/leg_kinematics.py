"""The leg chain's forward kinematics over a batch: the whole robot's CoM and the joints' world
placements at q [B, n], for a serial chain of 1-DoF joints on a body fixed to the world.

Joint k's placement·exp(q_k [a_k]×) = E0 + sin q_k·E1 + (1 − cos q_k)·E2 (Rodrigues, E1 = E0
[a]×, E2 = E0 [a]×²); all joints' at once, 4 × 4 blocks flattened side by side: local0 +
[sin q, 1 − cos q] @ trig, one BLAS call. The frames follow by stacked 4 × 4 products, the CoM
by Σ m_k frames_k (c_k, 1) over the bodies and the foot's fixed m c, divided by M.

:meth:`ChainKinematics.com_and_top` gives the CoM and the last frame from one C call, and
:meth:`ChainKinematics.cos_tilt_and_com` the CoM and the top body's tilt
(``robots/_leg_kinematics.c``), without numpy's ~20 calls and temporaries: at B = 1024, 0.19 ms
against 0.72 ms, its sin and cos included (AMD EPYC, one thread). The numpy lines
(:meth:`ChainKinematics.frames`) are the reference, and run where the C is not built; the C adds
in its own order, so the two agree to rounding (1e-14), and the C's rows do not depend on the
batch size.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

try:
    from robots import _leg_kinematics
except ImportError:  # built where pip had a C compiler (setup.py)
    _leg_kinematics = None


class ChainKinematics:
    """CoM [B, 3] and joint placements [B, 4, 4] of a serial chain at q [B, n], batched.

    Args:
        model: the chain: joint k (1-DoF, revolute) the child of joint k − 1, the first on
            the universe.
        axes: each joint's unit axis in its own frame.
        base_mass, base_lever: the mass and CoM of the body fixed to the world (the foot).
    """

    def __init__(self, model: pin.Model, axes: list[np.ndarray], base_mass: float,
                 base_lever: np.ndarray):  # fmt: skip
        n = model.nq
        self.n = n
        self.local0, self.trig = np.zeros(16 * n), np.zeros((2 * n, 16 * n))
        self.levers = []  # m_k (c_k, 1): each body's mass times its homogeneous CoM
        basis = np.zeros((n, 3, 16))  # the C's (E0, E1, E2) per joint
        for i, (x, axis, y) in enumerate(zip(model.jointPlacements[1:], axes, model.inertias[1:],
                                             strict=True)):  # fmt: skip
            k = np.zeros((4, 4))
            k[:3, :3] = pin.skew(axis)
            e0, block = x.homogeneous, slice(16 * i, 16 * i + 16)
            self.local0[block], self.trig[i, block] = e0.ravel(), (e0 @ k).ravel()
            self.trig[n + i, block] = (e0 @ k @ k).ravel()
            basis[i] = self.local0[block], self.trig[i, block], self.trig[n + i, block]
            self.levers.append(y.mass * np.append(y.lever, 1.0))
        self.base = base_mass * base_lever  # Σ m c starts at the base's
        self.mass = np.array([y.mass for y in model.inertias[1:]]).sum() + base_mass
        self.base_mass, self._mass = base_mass, np.array([self.mass])
        self.basis, self._lever_rows = basis, np.array(self.levers).reshape(n, 4)
        """[n, 3, 16]: joint k's (E0, E1, E2), its placement·exp(q [a]×) = E0 + sin q·E1 +
        (1 − cos q)·E2, row-major 4 × 4."""

    @property
    def compiled(self) -> bool:
        """Whether the C call runs (it is built)."""
        return _leg_kinematics is not None

    def trig_rows(self, q: np.ndarray) -> np.ndarray:
        """[sin q, 1 − cos q] [B, 2n], written in place (half the time of a concatenate of new
        arrays, the same numbers)."""
        b, n = q.shape
        trig = np.empty((b, 2 * n))
        np.sin(q, out=trig[:, :n])
        np.cos(q, out=trig[:, n:])
        np.subtract(1.0, trig[:, n:], out=trig[:, n:])
        return trig

    def frames(self, q: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """(CoM [B, 3], the joints' world placements [B, 4, 4] each) at q [B, n]: numpy."""
        b, n = q.shape
        local = self.trig_rows(q) @ self.trig  # one BLAS call
        local += self.local0
        local = local.reshape(b, n, 4, 4)
        weighted = self.base
        frames = []
        for k, lever in enumerate(self.levers):
            frames.append(np.ascontiguousarray(local[:, 0]) if k == 0 else frames[-1] @ local[:, k])
            weighted = weighted + (frames[-1].reshape(4 * b, 4) @ lever).reshape(b, 4)[:, :3]
        return weighted / self.mass, frames

    def com_and_top(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(CoM [B, 3], the last joint's world placement [B, 4, 4]) at q [B, n]: the C call
        where it is built, else :meth:`frames`."""
        if _leg_kinematics is not None:
            return self.chain(q)[:2]
        com, frames = self.frames(q)
        return com, frames[-1]

    def cos_tilt_and_com(self, q: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, ...]:
        """(cos tilt [B], CoM [B, 3]) at q [B, n]: the top body's :func:`tilt_cosine` from the
        rotation ``reference`` [3, 3] and the CoM; the C call where it is built, else
        :meth:`frames`."""
        if _leg_kinematics is not None:
            com, _, cos = self.chain(q, reference)
            return cos, com
        com, frames = self.frames(q)
        return tilt_cosine(reference, frames[-1][:, :3, :3]), com

    def chain(self, q: np.ndarray, reference: np.ndarray | None = None,
              levers: np.ndarray | None = None, mass: np.ndarray | None = None,
              ) -> tuple:  # fmt: skip
        """The C call (robots/_leg_kinematics.c): (CoM, top placement, cos tilt from
        ``reference`` or None); ``levers`` [B, n, 4] = m_k (c_k, 1) and ``mass`` [B] = M each
        row's own (robots on their own plants, :meth:`row_levers`), None: the model's."""
        b = len(q)
        com, top = np.empty((b, 3)), np.empty((b, 4, 4))
        cos = None if reference is None else np.empty(b)
        if reference is not None:
            reference = np.ascontiguousarray(reference, dtype=np.float64)
        if levers is None:
            levers, mass = self._lever_rows, self._mass
        _leg_kinematics.chain(np.ascontiguousarray(q, dtype=np.float64), self.basis, levers,
                              self.base, mass, com, top, reference, cos)  # fmt: skip
        return com, top, cos

    def row_levers(self, masses: np.ndarray, levers: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(m_k (c_k, 1) [B, n, 4], M [B]) of rows with their own link masses [B, n] and CoMs
        [B, n, 3] (each in its joint's frame), the foot's unchanged: :meth:`chain`'s."""
        rows = np.empty((*masses.shape, 4))
        rows[..., :3] = masses[..., None] * levers
        rows[..., 3] = masses
        return rows, masses.sum(-1) + self.base_mass


def tilt_cosine(reference: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """cos θ [B] of the angle θ of referenceᵀ·rotation [B, 3, 3]: (tr − 1) / 2, clipped to
    [−1, 1] (the trace of a product of rotations rounds a little past them)."""
    return np.clip((np.einsum("ij,bij->b", reference, rotation) - 1.0) / 2.0, -1.0, 1.0)

"""The ground's wrench on the foot of a serial chain standing on it, over a batch.

The chain's joints are revolute, the first on a foot at rest on the ground (the world). The
ground's wrench (f, n) on the foot, n about the world origin, is the bodies' momentum rate less
their weight, the foot's included: Newton–Euler's forward pass (Featherstone's RNEA, table 5.1)
with the base's acceleration −g,

    F = Σ_k (I_k A_k + V_k ×* I_k V_k) + I_foot·(−g)                                 (RNEA)

Two ways give it:

- ``robots/_ground_wrench.c`` runs that sum in world coordinates in one call, four members at a
  time (GCC's vector lanes: each lane the scalar arithmetic, the same bits with AVX or SSE2): at
  B = 1024, 0.22–0.25 ms against Pinocchio's 1.11–1.25 ms (AMD EPYC, one thread, same process).
- :func:`free_foot_model` puts the chain on a free-flyer foot: Pinocchio's RNEA of it, the base
  at rest at the ground's pose, has the wrench as its first six τ. It is the reference the C is
  tested against (the same wrench up to rounding: ≤ 4.5e-15 of each component's largest value,
  1.5e-14 for n_y, on random states; measured) and what runs where the C is not built.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

try:
    from robots import _ground_wrench
except ImportError:  # built where pip had a C compiler (setup.py)
    _ground_wrench = None


def free_foot_model(model: pin.Model, foot: pin.Inertia) -> pin.Model:
    """``model`` (its root welded to the ground) with the root on a free flyer carrying ``foot``.

    At the base's identity pose, with zero base velocity and acceleration, RNEA's first six τ
    are the wrench (f, n) the ground applies to the foot (Featherstone's RNEA: the root joint
    transmits the whole tree's momentum rate less its weight, the foot's included), in the world
    frame, n about the world origin.
    """
    free = pin.Model()
    free.name = f"{model.name}_free_foot"
    free.gravity = model.gravity
    base = free.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "foot_free_flyer")
    free.appendBodyToJoint(base, foot, pin.SE3.Identity())  # the foot's inertia, world frame
    for j in range(1, model.njoints):  # the chain, its parents shifted onto the base
        added = free.addJoint(
            base + model.parents[j], model.joints[j], model.jointPlacements[j], model.names[j]
        )
        free.appendBodyToJoint(added, model.inertias[j], pin.SE3.Identity())
    return free


class GroundWrench:
    """(f, n) [B, 6] of the ground on the foot (world frame, n about the origin) at (q, v, a).

    Args:
        model: the chain on the world: joint k (revolute) the child of joint k − 1.
        axes: each joint's unit axis in its own frame.
        basis: [n, 3, 16], joint k's (E0, E1, E2): placement·exp(q [a]×) = E0 + sin q·E1 +
            (1 − cos q)·E2 (:class:`robots.leg_kinematics.ChainKinematics`).
        foot: the foot's inertia in the world frame.
    """

    def __init__(self, model: pin.Model, axes: list[np.ndarray], basis: np.ndarray,
                 foot: pin.Inertia):  # fmt: skip
        self.free = free_foot_model(model, foot)
        """The chain on a free-flyer foot: Pinocchio's RNEA of it is the reference."""
        self._free_data = self.free.createData()
        self._pools: dict[int, pin.ModelPool] = {}  # threads → the free model's pool
        self._axes = np.ascontiguousarray(axes, dtype=np.float64)
        self._basis = np.ascontiguousarray(basis, dtype=np.float64)
        self._bodies = np.array(
            [np.concatenate(([y.mass], y.lever, y.inertia.ravel())) for y in model.inertias[1:]]
        )
        self._foot = np.concatenate(([foot.mass], foot.lever))
        self._gravity = np.array(model.gravity.linear, dtype=np.float64)

    @property
    def compiled(self) -> bool:
        """Whether the C call runs (it is built)."""
        return _ground_wrench is not None

    def __call__(self, q: np.ndarray, v: np.ndarray, a: np.ndarray, threads: int = 1,
                 bodies: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
        """The wrench: the C call where it is built, else :meth:`pinocchio`. ``bodies``
        [B, n, 13]: each row's own links (:meth:`row_bodies`; robots on their own plants, the C
        call only), None: the model's."""
        if _ground_wrench is None:
            if bodies is not None:
                raise RuntimeError("per-row bodies need robots/_ground_wrench.c built")
            return self.pinocchio(q, v, a, threads)
        q, v, a = (np.ascontiguousarray(x, dtype=np.float64) for x in (q, v, a))
        out = np.empty((len(q), 6))
        _ground_wrench.wrench(q, v, a, self._basis, self._axes,
                              self._bodies if bodies is None else bodies, self._foot,
                              self._gravity, out)  # fmt: skip
        return out

    @staticmethod
    def row_bodies(masses: np.ndarray, levers: np.ndarray, inertias: np.ndarray) -> np.ndarray:
        """[B, n, 13]: each row's links (m, CoM [3], rotational inertia about the CoM [3, 3]),
        from masses [B, n], CoMs [B, n, 3] and inertias [B, n, 3, 3] (each in its joint's frame)."""
        b, n = masses.shape
        out = np.empty((b, n, 13))
        out[..., 0], out[..., 1:4] = masses, levers
        out[..., 4:] = inertias.reshape(b, n, 9)
        return out

    def pinocchio(
        self, q: np.ndarray, v: np.ndarray, a: np.ndarray, threads: int = 1
    ) -> np.ndarray:
        """The wrench from Pinocchio's RNEA of :attr:`free`: per member below B = 2, else one
        ``pin.rneaInParallel`` call on ``threads``."""
        free, b = self.free, len(q)
        q_free = np.zeros((b, free.nq))  # the base at the ground's pose: (0, 0, 0; quat 0 0 0 1)
        q_free[:, 6], q_free[:, 7:] = 1.0, q
        v_free, a_free = np.zeros((b, free.nv)), np.zeros((b, free.nv))
        v_free[:, 6:], a_free[:, 6:] = v, a
        tau_free = np.empty((b, free.nv))
        if b < 2:
            for i in range(b):
                tau_free[i] = pin.rnea(free, self._free_data, q_free[i], v_free[i], a_free[i])
        else:
            if threads not in self._pools:
                self._pools[threads] = pin.ModelPool(free, threads)
            # Pinocchio's parallel calls write only into Fortran-ordered (n, B): [B, n] C arrays .T
            pin.rneaInParallel(threads, self._pools[threads], q_free.T, v_free.T, a_free.T,
                               tau_free.T)  # fmt: skip
        return tau_free[:, :6]

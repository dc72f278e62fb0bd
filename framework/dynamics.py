"""Batched forward dynamics (Pinocchio ABA) and the fixed-step integrators.

State tensors are ``[B, nq]`` / ``[B, nv]`` float64 on the CPU. ``pin.aba`` is called per
member for small batches; large batches use ``pin.abaInParallel`` over a ``ModelPool``.
Configurations move on the model's manifold (:mod:`framework.configuration`): q + h v for
revolute and prismatic joints, ``pin.integrate`` for continuous, spherical and free-flyer ones.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import pinocchio as pin
import torch

from framework.configuration import ConfigurationSpace

try:  # RK4's stage arithmetic in C (optional: built where pip had a C compiler)
    from framework import _rk4
except ImportError:  # pragma: no cover - an install without a compiler
    _rk4 = None

MANY_THREADS_FROM = 1024
"""From this batch size on, pin.abaInParallel runs on torch's thread count, below on one thread."""
Integrator = Literal["euler", "rk4"]
INTEGRATORS = ("euler", "rk4")


def aba_key(*arrays: np.ndarray) -> tuple:
    """ABA's inputs bit for bit: each array's shape, dtype and bytes (NaN equals itself); a
    stepper reuses the sensors' acceleration only where its inputs' key is the same."""
    return tuple((x.shape, x.dtype.str, x.tobytes()) for x in arrays)


def inverse_mass(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """M(q)⁻¹ [nv, nv], whole (Pinocchio's computeMinverse fills only its upper triangle)."""
    m_inv = pin.computeMinverse(model, data, q)
    return np.triu(m_inv) + np.triu(m_inv, 1).T


class Dynamics:
    """ẍ = ABA(q, v, τ) for a batch of B copies of one Pinocchio model.

    Args:
        model: the Pinocchio model (any joints; nq may differ from nv).
        batch_size: B, the number of independent robots.
        parallel_threshold: at or above this B, use ``pin.abaInParallel``.
    """

    def __init__(self, model: pin.Model, batch_size: int, parallel_threshold: int = 64):
        self.model = model
        self.space = ConfigurationSpace(model)
        self.batch_size = batch_size
        self.parallel = batch_size >= parallel_threshold
        if self.parallel:
            # with the passive OpenMP wait policy (framework/tools/entry.py) waking a thread team
            # costs ~80 µs per call: one thread is as fast or faster below ~1,000 robots (here,
            # pendulum: 50 vs 130 µs at 242, 213 vs 230 at 1,024, 864 vs 571 at 4,096 robots)
            many = batch_size >= MANY_THREADS_FROM
            self.num_threads = max(1, torch.get_num_threads()) if many else 1
            self.pool = pin.ModelPool(model, self.num_threads)
        else:
            self.datas = [model.createData() for _ in range(batch_size)]

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Joint accelerations ``[B, nv]`` from Featherstone's ABA (numpy in, numpy out)."""
        if self.parallel:
            a = np.empty_like(v)
            threads = torch.get_num_threads()
            # abaInParallel writes only into a Fortran-ordered (nv, B) array: a [B, nv] C array .T
            pin.abaInParallel(self.num_threads, self.pool, q.T, v.T, tau.T, a.T)
            torch.set_num_threads(threads)  # Pinocchio's OpenMP shares torch's libgomp
            return a
        if len(q) == 1:  # one robot: pin.aba's own new array, no copy
            return pin.aba(self.model, self.datas[0], q[0], v[0], tau[0])[None]
        a = np.empty_like(v)
        for i in range(len(q)):  # up to B rows (a closed loop may step only its live robots)
            a[i] = pin.aba(self.model, self.datas[i], q[i], v[i], tau[i])
        return a

    def step(
        self,
        q: torch.Tensor,
        v: torch.Tensor,
        tau: np.ndarray,
        dt: float,
        integrator: Integrator = "rk4",
        substeps: int = 1,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Advance (q, v) by one control period ``dt`` with τ [B, nv] held (zero-order hold).

        The integrator runs on numpy views of the tensors: Pinocchio works in numpy, and
        numpy's per-operation cost is a fraction of torch's at the small batch sizes.
        """
        qn, vn = np.ascontiguousarray(q.numpy()), np.ascontiguousarray(v.numpy())
        taun = np.ascontiguousarray(tau)
        h = dt / substeps
        for _ in range(substeps):
            if integrator == "euler":
                # semi-implicit (symplectic) Euler: v' = v + h a(q, v); q' = q ⊕ h v'
                vn = vn + h * self.acceleration(qn, vn, taun)
                qn = self.space.integrate(qn, h * vn)
            elif self.space.vector_space:
                qn, vn = self._rk4(qn, vn, taun, h)
            else:
                qn, vn = self._rk4_manifold(qn, vn, taun, h)
        return torch.from_numpy(qn), torch.from_numpy(vn)

    def _rk4(self, q, v, tau, h):
        """Classical 4th-order Runge–Kutta on ẋ = (v, ABA(q, v, τ)); its stage arithmetic in
        one C call where ``framework._rk4`` is built (the same bits: the same operations in the
        same order), the numpy lines below otherwise."""
        if _rk4 is not None and q.dtype == v.dtype == tau.dtype == np.float64:
            # q2, v2, q3, v3, q4, v4, q', v': the stages and the result, fresh each step
            out = np.empty((8, *v.shape))
            stages = tuple(out)
            own = type(self).acceleration is Dynamics.acceleration  # C-contiguous float64
            accel = self.acceleration if own else self._contiguous_acceleration
            _rk4.rk4(accel, q, v, tau, float(h), *stages)
            return stages[6], stages[7]
        a1 = self.acceleration(q, v, tau)
        v2 = v + 0.5 * h * a1
        a2 = self.acceleration(q + 0.5 * h * v, v2, tau)
        v3 = v + 0.5 * h * a2
        a3 = self.acceleration(q + 0.5 * h * v2, v3, tau)
        v4 = v + h * a3
        a4 = self.acceleration(q + h * v3, v4, tau)
        q_next = q + (h / 6.0) * (v + 2.0 * (v2 + v3) + v4)
        v_next = v + (h / 6.0) * (a1 + 2.0 * (a2 + a3) + a4)
        return q_next, v_next

    def _contiguous_acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """A subclass's :meth:`acceleration` as the C stages read it: C-contiguous float64."""
        return np.ascontiguousarray(self.acceleration(q, v, tau), dtype=np.float64)

    def _rk4_manifold(self, q, v, tau, h):
        """RK4 in the exponential chart δ ↦ q ⊕ δ at q (Munthe-Kaas): the stages move δ, whose
        rate is J(q, δ)⁻¹ v (:meth:`ConfigurationSpace.chart_velocity`); fourth order on SO(3)
        and SE(3) too. With q ⊕ δ = q + δ it is :meth:`_rk4` exactly."""
        space = self.space
        a1 = self.acceleration(q, v, tau)
        d1 = v
        e2, v2 = 0.5 * h * d1, v + 0.5 * h * a1
        q2 = space.integrate(q, e2)
        d2, a2 = space.chart_velocity(q, e2, v2), self.acceleration(q2, v2, tau)
        e3, v3 = 0.5 * h * d2, v + 0.5 * h * a2
        q3 = space.integrate(q, e3)
        d3, a3 = space.chart_velocity(q, e3, v3), self.acceleration(q3, v3, tau)
        e4, v4 = h * d3, v + h * a3
        q4 = space.integrate(q, e4)
        d4, a4 = space.chart_velocity(q, e4, v4), self.acceleration(q4, v4, tau)
        q_next = space.integrate(q, (h / 6.0) * (d1 + 2.0 * (d2 + d3) + d4))
        v_next = v + (h / 6.0) * (a1 + 2.0 * (a2 + a3) + a4)
        return q_next, v_next

"""The configuration manifold of a model: q ⊕ δ (``pin.integrate``), q₁ ⊖ q₀ (``pin.difference``).

For revolute and prismatic joints q lives in a vector space (nq = nv) and both are plain
addition and subtraction, done on the whole batch at once. Continuous joints (q = (cos θ, sin θ)),
spherical joints and free-flyers (quaternions) have nq ≠ nv: q is moved along the tangent
vector δ [nv] by Pinocchio's exponential map, one robot at a time.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def is_vector_space(model: pin.Model) -> bool:
    """True if ``pin.integrate(q, δ) = q + δ`` for this model (every joint a vector space).

    Checked numerically at a few configurations near neutral, so composite and mimic joints
    are classified by what Pinocchio does, not by their names.
    """
    if model.nq != model.nv:
        return False
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = pin.neutral(model) + 0.3 * rng.standard_normal(model.nq)
        d = rng.standard_normal(model.nv)
        if not np.allclose(pin.integrate(model, q, d), q + d, rtol=0, atol=1e-12):
            return False
    return True


class ConfigurationSpace:
    """Batched ⊕, ⊖ and the exponential chart's velocity map on one model's configurations.

    Arrays are float64 numpy, q ``[B, nq]``, tangent vectors ``[B, nv]``.
    """

    def __init__(self, model: pin.Model):
        self.model = model
        self.nq, self.nv = model.nq, model.nv
        self.vector_space = is_vector_space(model)

    def integrate(self, q: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """q ⊕ δ: the configuration reached from q along the constant tangent velocity δ in 1 s."""
        if self.vector_space:
            return q + delta
        return np.stack([pin.integrate(self.model, q[i], delta[i]) for i in range(len(q))])

    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """q₁ ⊖ q₀: the tangent vector δ [B, nv] at q₀ with q₀ ⊕ δ = q₁."""
        if self.vector_space:
            return q1 - q0
        q0 = np.broadcast_to(q0, q1.shape)
        return np.stack([pin.difference(self.model, q0[i], q1[i]) for i in range(len(q1))])

    def chart_velocity(self, q: np.ndarray, delta: np.ndarray, v: np.ndarray) -> np.ndarray:
        """δ̇ [B, nv] of the chart δ ↦ q ⊕ δ at q, for the velocity v at q ⊕ δ: J(q, δ)⁻¹ v, with
        J = ∂(q ⊕ δ)/∂δ (``pin.dIntegrate``, ARG1). Identity in a vector space and for
        continuous joints (SO(2) commutes); needed for RK4 to keep its order on SO(3) and SE(3).
        """
        if self.vector_space:
            return v
        out = np.empty_like(v)
        for i in range(len(v)):
            jac = pin.dIntegrate(self.model, q[i], delta[i], pin.ArgumentPosition.ARG1)
            out[i] = np.linalg.solve(jac, v[i])
        return out

    def neutral(self) -> np.ndarray:
        """``pin.neutral``: the model's reference configuration [nq]."""
        return pin.neutral(self.model).copy()

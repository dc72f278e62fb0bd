"""The energy-shaping swing-up with an LQR catch: the global model-based reference.

It is to swing-up tasks (:mod:`framework.swingup`) what the LQR is to balance tasks: the
reference row of every evaluation and ``learner=reference``. Energies are Pinocchio's
(``computeKineticEnergy``, ``computePotentialEnergy``), M(q) its CRBA and h(q, v) its
``nonLinearEffects``; E_up is the potential energy upright at rest.

Away from upright the controller pumps energy (Åström & Furuta 2000):

- fully actuated (the pendulum): E = ½ vᵀMv + P(q), Ė = vᵀu, so
  u = k_E (E_up − E) sgn(v)                                                     (AF eq. 8)
  raises E monotonically to E_up (sgn(0) = +1: it leaves the hanging rest);
- under-actuated (the cart-pole, the acrobot): collocated partial feedback linearisation
  (Spong 1995, eq. 9) makes the actuated dofs' acceleration a the input,
  τ_a = (M_aa − M_ap M_pp⁻¹ M_pa) a + h_a − M_ap M_pp⁻¹ h_p,
  and the energy pumped is the passive dofs' E_p = ½ v_pᵀ M_pp v_p + P(q) (the pole's, with
  the actuated rates at 0), whose rate is Ė_p = −v_pᵀ M_pa a + (terms free of a); so
  a = k_E (E_up − E_p) sgn(−M_ap v_p) − k_p (q_a − q_a,up) − k_d v_a           (AF eq. 10)
  the PD term keeping the actuated joints near their upright values (the cart near the
  track's centre, the elbow straight). That is ``swingup.reference_law=passive``;
  ``total`` (Spong 1996, for the acrobot) pumps the total energy through the actuated rates,
  whose rate is Ė = v_aᵀ τ_a, on top of the PFL of the PD alone:
  τ_a = −k_E (E − E_up) v_a + PFL(−k_p (q_a − q_a,up) − k_d v_a)              (Spong 1996)

The discrete LQR of the balance task (Q = diag(w on the angles, 1 on the rates), R = I,
:func:`~framework.control.lqr.lqr_gain`, on the wrapped angles' offsets) catches it within the
upright region (:meth:`~framework.swingup.SwingUp.goal`), or, with ``swingup.reference_catch``
c > 0, where its cost-to-go δxᵀ S δx < c. The command is clipped to the effort limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import torch

from framework.control.linearize import linearize
from framework.control.lqr import lqr_gain
from framework.errors import ConfigError
from framework.swingup import SwingUp, wrap


@dataclass
class EnergyGains:
    """The reference's gains (``robot.swingup.reference_*``)."""

    energy: float
    """k_E: N·m per J of energy missing (fully actuated), or m/s² (rad/s²) per J."""
    kp: float
    """k_p of the actuated joints' PD (under-actuated robots only), 1/s²."""
    kd: float
    """k_d, 1/s."""


def sgn(x: np.ndarray) -> np.ndarray:
    """sign(x) with sgn(0) = +1."""
    return np.where(x >= 0, 1.0, -1.0)


class EnergySwingUp:
    """obs [N, d] → u [N, nu]: energy pumping, LQR catch in the upright region (module doc).

    Raises ConfigError naming ``robot.task`` where it does not apply: the robot is not a swing-up
    task, or it has no actuator on an energy path (no passive dof coupled to an actuated one).
    """

    def __init__(self, robot, dt: float, gains: EnergyGains | None = None):
        if not isinstance(robot, SwingUp):
            raise ConfigError("robot.task", robot.cfg.task, "swingup (the energy reference "
                              "swings a robot up; its balance task has the LQR)")  # fmt: skip
        s = robot.swingup
        self.robot, self.model = robot, robot.model
        self.gains = gains or EnergyGains(s.reference_gain, s.reference_kp, s.reference_kd)
        self.data = self.model.createData()
        nv = self.model.nv
        self.actuated = np.asarray(robot.actuated_dofs)
        self.passive = np.setdiff1d(np.arange(nv), self.actuated)
        self.q_up = robot.q_up.numpy()
        self.wrapped = robot.wrapped_q  # nq = nv on a swing-up robot (its joints: 1 dof each)
        self.e_up = robot.potential_range[1]
        self.limit = torch.as_tensor(robot.effort_bound())
        lin = linearize(robot, dt=dt)
        weights = np.ones(2 * nv)
        weights[self.wrapped] = s.reference_angle_weight
        self.gain, cost = lqr_gain(lin, np.diag(weights), np.eye(robot.nu), discrete=True)
        self.cost_to_go = torch.as_tensor(np.asarray(cost), dtype=torch.float64)
        self.law, self.catch_cost = s.reference_law, s.reference_catch
        self.u_eq = np.asarray(lin.tau_eq, float)
        if len(self.passive):
            m = pin.crba(self.model, self.data, self.q_up)
            coupling = np.abs(np.triu(m) + np.triu(m, 1).T)[np.ix_(self.actuated, self.passive)]
            if not coupling.max() > 1e-12:
                what = f"{robot.cfg.name}: no inertial coupling"
                raise ConfigError(
                    "robot.task",
                    "swingup",
                    f"a robot whose actuators reach its passive joints ({what})",
                )

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """E = ½ vᵀM(q)v + P(q) (J), Pinocchio's."""
        m, d = self.model, self.data
        return float(pin.computeKineticEnergy(m, d, q, v) + pin.computePotentialEnergy(m, d, q))

    def pump(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The energy-pumping command u [nu] at one state (module doc)."""
        g, a_idx, p_idx = self.gains, self.actuated, self.passive
        if len(p_idx) == 0:
            return g.energy * (self.e_up - self.energy(q, v)) * sgn(v[a_idx])  # AF eq. 8
        m, d = self.model, self.data
        mass = pin.crba(m, d, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        h = pin.nonLinearEffects(m, d, q, v)
        v_p = np.zeros_like(v)
        v_p[p_idx] = v[p_idx]
        e_p = self.energy(q, v_p)
        m_ap, m_pp = mass[np.ix_(a_idx, p_idx)], mass[np.ix_(p_idx, p_idx)]
        dq = q - self.q_up
        dq[self.wrapped] = np.remainder(dq[self.wrapped] + np.pi, 2 * np.pi) - np.pi
        a = -g.kp * dq[a_idx] - g.kd * v[a_idx]
        if self.law == "passive":
            a = a + g.energy * (self.e_up - e_p) * sgn(-m_ap @ v[p_idx])  # AF eq. 10
        pp_inv_pa = np.linalg.solve(m_pp, mass[np.ix_(p_idx, a_idx)])
        pp_inv_hp = np.linalg.solve(m_pp, h[p_idx])
        reduced = mass[np.ix_(a_idx, a_idx)] - m_ap @ pp_inv_pa
        tau = reduced @ a + h[a_idx] - m_ap @ pp_inv_hp  # Spong 1995 eq. 9
        if self.law == "total":
            tau = tau - g.energy * (self.energy(q, v) - self.e_up) * v[a_idx]  # Spong 1996
        return tau

    def offset(self, q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """δx [N, 2 nv] = (q − q_up with wrapped angles, v)."""
        dq = q - torch.as_tensor(self.q_up)
        w = self.robot.wrapped_q
        dq[:, w] = wrap(dq[:, w])
        return torch.cat((dq, v), -1)

    def catches(self, q: torch.Tensor, v: torch.Tensor, dx: torch.Tensor) -> torch.Tensor:
        """Bool [N]: where the LQR acts (module doc); dx = :meth:`offset` (q, v)."""
        if self.catch_cost <= 0:
            return self.robot.goal(q, v)
        return ((dx @ self.cost_to_go) * dx).sum(-1) < self.catch_cost

    def catch(self, dx: torch.Tensor) -> torch.Tensor:
        """u = u_eq − K δx [N, nu]."""
        return torch.as_tensor(self.u_eq) - dx @ torch.as_tensor(self.gain).T

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        """The command [N, nu] for observations [N, d], within the effort limit."""
        q, v = self.robot.state_from_observation(obs.reshape(-1, obs.shape[-1]))
        dx = self.offset(q, v)
        up = self.catches(q, v, dx)
        u = self.catch(dx)
        qn, vn = q.numpy(), v.numpy()
        for i in (~up).nonzero().flatten().tolist():
            u[i] = torch.from_numpy(self.pump(qn[i], vn[i]))
        u = torch.maximum(torch.minimum(u, self.limit), -self.limit)
        return u.reshape(*obs.shape[:-1], -1)

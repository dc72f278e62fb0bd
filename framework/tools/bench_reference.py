"""The bench's reference row: the paper's learner as a newcomer would write it, numpy + pin.aba.

One pendulum, a Python loop over control steps, numpy arrays of 2 and 100 entries: the
normalized RBF features, V̂ = wᵀφ, the action u = u_max tanh(w_aᵀφ) + σn (clipped),
RK4 on ``pin.aba`` with τ held over the period, δ = r + γV̂(x') − V̂(x) (V̂(x') = 0 at a
failure), the residual-gradient critic step w += η δ (φ − γφ') (eq. 9) and the actor step
w_a += η_a δ n φ (eq. 10), re-initialisation after a failure. Its constants come from the
default config (the paper's), the pendulum from its URDF. It is not bit-identical to
pinrl's run (numpy's exp, sums and tanh round differently) but learns alike: fed pinrl's own
noise draws it fails at the same steps (tests/framework/test_bench.py).

``pinrl-bench`` times it beside pinrl's own runs, and prints pinrl's ratios to it.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from framework.config import compose_train_config


def reference_config(sim_time: float = 120.0):
    """The default (paper) TrainConfig the reference reads its constants from."""
    return compose_train_config([f"sim_time={sim_time}"])


def paper_loop(cfg, seed: int = 0, noise: np.ndarray | None = None) -> list[int]:
    """One learning run of the paper's algorithm under ``cfg``; returns its failure steps.

    ``noise``: the exploration draws n_k to use (e.g. pinrl's own, to compare the two
    step by step); default: numpy's standard normal generator seeded with ``seed``.
    """
    lc, rc, dt, sim_time = cfg.learner, cfg.robot, cfg.env.dt, cfg.sim_time
    model = pin.buildModelFromUrdf(rc.urdf)
    data = model.createData()
    u_max, x_f = lc.u_max, rc.failure_angle
    gamma, eta, eta_a = lc.gamma, lc.critic_lr, lc.actor_lr
    v_max = 1.0 / (1.0 - gamma)
    axes = [np.linspace(lo, hi, n) for lo, hi, n in
            zip(lc.rbf.low, lc.rbf.high, lc.rbf.num_centres)]  # fmt: skip
    centres = np.array([[a, b] for a in axes[0] for b in axes[1]])
    widths = np.array([(n - 1) / (hi - lo) for lo, hi, n in
                       zip(lc.rbf.low, lc.rbf.high, lc.rbf.num_centres)])  # fmt: skip
    steps = round(sim_time / dt)
    draws = np.random.default_rng(seed).standard_normal(steps) if noise is None else noise

    def features(x):
        d2 = np.sum((widths * (x - centres)) ** 2, axis=1)
        a = np.exp(-(d2 - d2.min()))
        return a / a.sum()

    def reward(angle):
        return (math.cos(angle) - math.cos(x_f)) / (1.0 - math.cos(x_f))

    w, wa = np.zeros(len(centres)), np.zeros(len(centres))
    q, v = np.array(rc.reinit_state[:1]), np.array(rc.reinit_state[1:])
    failures = []
    for k in range(steps):
        phi = features(np.array([q[0], v[0]]))
        value = phi @ w
        sigma = lc.sigma0 * min(1.0, max(lc.sigma_floor, (v_max - value) / v_max))
        n = draws[k]
        u = min(max(u_max * math.tanh(phi @ wa) + sigma * n, -u_max), u_max)
        tau = np.array([u])
        a1 = pin.aba(model, data, q, v, tau)  # RK4, τ held
        v2 = v + 0.5 * dt * a1
        a2 = pin.aba(model, data, q + 0.5 * dt * v, v2, tau)
        v3 = v + 0.5 * dt * a2
        a3 = pin.aba(model, data, q + 0.5 * dt * v2, v3, tau)
        v4 = v + dt * a3
        a4 = pin.aba(model, data, q + dt * v3, v4, tau)
        q_next = q + dt / 6.0 * (v + 2.0 * (v2 + v3) + v4)
        v_next = v + dt / 6.0 * (a1 + 2.0 * (a2 + a3) + a4)
        failed = abs(q_next[0]) >= x_f
        direction = phi if failed else phi - gamma * features(np.array([q_next[0], v_next[0]]))
        delta = reward(q_next[0]) - direction @ w  # eq. 6
        w = w + eta * delta * direction  # eq. 9
        wa = wa + eta_a * delta * n * phi  # eq. 10
        q, v = q_next, v_next
        if failed:
            failures.append(k)
            q, v = np.array(rc.reinit_state[:1]), np.array(rc.reinit_state[1:])
    return failures

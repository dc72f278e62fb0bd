"""The compiled passes of ``learner.kernel: fused`` (numba): φ, the act and the update.

Imported only when a fused learner is built (importing numba costs ~0.3 s). Compiled once per
machine and cached beside this file; loading the cache costs ~0.4 s a process.
"""

from __future__ import annotations

import math

import numba
import numpy as np


def _jit(fn=None, inline: str = "never"):
    """numba.njit with this module's options, cached on disk. reassoc: sums may be reordered
    (vectorised); contract: a·b + c may be one rounding."""
    if fn is None:
        return lambda f: _jit(f, inline)
    flags = {"reassoc", "contract"}
    return numba.njit(cache=True, nogil=True, error_model="numpy", fastmath=flags, inline=inline)(
        fn
    )


@_jit(inline="always")
def _phi_row(x, grid, counts, p, out):
    """φ(x) [K] into out: one normalized 1-D Gaussian per dimension, then their outer product,
    last dimension fastest (sec. III).

    On dimension i the centres are c_j = c_0 + j h and z_j = s(x − c_j) = t − jα (α = s h),
    so a_{j+1}/a_j = exp(2α z_j − α²) and each ratio is the one before times G = exp(−2α²):
    from the nearest centre (a = 1, the softmax's shift) outwards every ratio is ≤ 1, and
    the n_i exponentials are 2 (grid[i] = c_0, s, α, G)."""
    for i in range(grid.shape[0]):
        c0, s, alpha, g = grid[i, 0], grid[i, 1], grid[i, 2], grid[i, 3]
        n = counts[i]
        t = (x[i] - c0) * s
        if not math.isfinite(t):  # NaN or ±inf in: NaN out, as the torch kernel gives
            for j in range(n):
                p[i, j] = np.nan
            continue
        top = min(max(round(t / alpha), 0.0), n - 1.0)  # the nearest centre
        near = int(top)
        z = t - near * alpha
        p[i, near] = 1.0
        total, e, r = 1.0, 1.0, math.exp(2.0 * alpha * z - alpha * alpha)
        for j in range(near + 1, n):  # upwards
            e *= r
            r *= g
            p[i, j] = e
            total += e
        e, r = 1.0, math.exp(-2.0 * alpha * z - alpha * alpha)
        for j in range(near - 1, -1, -1):  # downwards
            e *= r
            r *= g
            p[i, j] = e
            total += e
        inv = 1.0 / total
        for j in range(n):
            p[i, j] *= inv
    if grid.shape[0] == 2:  # the common case, written out: the compiler vectorises it
        m = counts[1]
        for j in range(counts[0]):
            f = p[0, j]
            for k in range(m):
                out[j * m + k] = f * p[1, k]
        return
    n = counts[0]
    for j in range(n):
        out[j] = p[0, j]
    for i in range(1, grid.shape[0]):  # expand in place from the back: new[j·m + l] = old[j]·p_l
        m = counts[i]
        for j in range(n - 1, -1, -1):
            f = out[j]
            for k in range(m):
                out[j * m + k] = f * p[i, k]
        n *= m


@_jit
def act_kernel(obs, cached, cache_obs, cache_value, cache_pre, phi, w, w_a, noise, sigma0,
               v_max, floor, u_max, clip, grid, counts, p,
               value, sigma, u):  # fmt: skip
    """V̂ = φᵀw (eq. 2), A = φᵀw_a, σ from V̂ (sec. I-C), u = u_max·tanh(A) + σn (eq. 11).

    A member whose x equals the x' of the last update (``cached``) takes φ, V̂ and A from
    it; the others' φ(x) are computed into ``phi``."""
    nu = w_a.shape[2]
    for b in range(obs.shape[0]):
        same = cached
        if same:
            for i in range(obs.shape[1]):
                if obs[b, i] != cache_obs[b, i]:
                    same = False
        if same:
            value[b] = cache_value[b]
            for j in range(nu):
                u[b, j] = cache_pre[b, j]
        else:
            row = phi[b]
            _phi_row(obs[b], grid, counts, p, row)
            v = 0.0
            for k in range(len(row)):
                v += row[k] * w[b, k]
            value[b] = v
            for j in range(nu):
                a = 0.0
                for k in range(len(row)):
                    a += row[k] * w_a[b, k, j]
                u[b, j] = a
        s = 1.0 - value[b] / v_max  # σ = σ0·clip(1 − V̂/V_max, floor, 1); NaN stays NaN
        if s < floor:
            s = floor
        if s > 1.0:
            s = 1.0
        sigma[b] = sigma0 * s
        for j in range(nu):
            a = u_max * math.tanh(u[b, j]) + sigma[b] * noise[b, j]  # eq. 11
            if clip:
                if a > u_max:
                    a = u_max
                if a < -u_max:
                    a = -u_max
            u[b, j] = a


@_jit
def update_kernel(phi, next_obs, reward, failed, noise, w, w_a, gamma, critic_lr, actor_lr,
                  penalty, mode, reinit_phi, grid, counts, p, next_phi, store, direction, delta,
                  cache_obs, cache_value, cache_pre, critic_trace, actor_trace, normalized,
                  critic_decay, actor_decay, tanh_gradient, u_max):  # fmt: skip
    """φ(x'), δ (eq. 6), w += η δ (φ − γφ') (eq. 9), w_a += η_A δ n φ (eq. 10), in place; then
    V̂(x') and A(x') with the new weights into the cache the next act reads. w_a and the actor
    trace are [B, K·nu] (views); ``store``: also write φ − γφ' into ``direction``.

    The switches, as in :meth:`RBFActorCritic._robust_steps`: ``normalized`` η/‖φ − γφ'‖²;
    a critic trace z ← γλ z + (φ − γφ') (``critic_decay`` = γλ ≥ 0; < 0: none); an actor
    trace z_a ← γλ_A z_a + n φ (``actor_decay``); ``tanh_gradient`` n·u_max(1 − tanh²A(x));
    traces are zeroed after a failure's step."""
    nu, many_reinit = cache_pre.shape[1], reinit_phi.shape[0] > 1
    plain = nu == 1 and not normalized and critic_decay < 0 and actor_decay < 0
    plain = plain and not tanh_gradient
    gain = np.empty(nu)
    for b in range(phi.shape[0]):
        x, nphi, wb, wa = phi[b], next_phi[b], w[b], w_a[b]
        _phi_row(next_obs[b], grid, counts, p, nphi)
        src, g = nphi, gamma  # the direction is φ − g·src
        if failed[b] and mode == 0:  # V̂(x') = 0 at a failure
            src, g = x, 0.0
        elif failed[b] and mode == 1:  # V̂(x') = V̂(re-initial state)
            src = reinit_phi[b if many_reinit else 0]
        dot, square = 0.0, 0.0
        if normalized:
            for k in range(len(x)):
                e = x[k] - g * src[k]
                dot += e * wb[k]
                square += e * e
        else:
            for k in range(len(x)):
                dot += (x[k] - g * src[k]) * wb[k]
        if store:
            for k in range(len(x)):
                direction[b, k] = x[k] - g * src[k]
        d = reward[b] - penalty * failed[b] - dot  # eq. 6
        delta[b] = d
        step = d if math.isfinite(d) else 0.0  # a diverged row moves no weight
        c, v = critic_lr * step, 0.0
        if normalized:  # η/‖φ − γφ'‖²: the step removes the fraction η of δ
            c = d * (critic_lr / max(square, 1e-12))
            c = c if math.isfinite(c) else 0.0
        if plain:  # the paper's eq. 9 and 10, one actuator: both steps in one pass
            a, pre = actor_lr * step * noise[b, 0], 0.0
            for k in range(len(x)):
                wb[k] += c * (x[k] - g * src[k])  # eq. 9
                wa[k] += x[k] * a  # eq. 10
                v += nphi[k] * wb[k]
                pre += nphi[k] * wa[k]
            cache_value[b], cache_pre[b, 0] = v, pre
        else:
            if critic_decay >= 0:
                z = critic_trace[b]
                for k in range(len(x)):
                    z[k] = z[k] * critic_decay + (x[k] - g * src[k])
                    wb[k] += c * z[k]  # eq. 9 along the trace
                    v += nphi[k] * wb[k]
                if failed[b]:
                    z[:] = 0.0
            else:
                for k in range(len(x)):
                    wb[k] += c * (x[k] - g * src[k])  # eq. 9
                    v += nphi[k] * wb[k]
            cache_value[b] = v
            for j in range(nu):
                gain[j] = noise[b, j]
                if tanh_gradient:  # ∂u/∂w_a = u_max(1 − tanh²A)φ, folded into n
                    pre = 0.0
                    for k in range(len(x)):
                        pre += x[k] * wa[k * nu + j]
                    t = math.tanh(pre)
                    gain[j] *= u_max * (1.0 - t * t)
            a = actor_lr * step
            for j in range(nu):
                pre = 0.0
                if actor_decay >= 0:
                    za = actor_trace[b]
                    for k in range(len(x)):
                        i = k * nu + j
                        za[i] = za[i] * actor_decay + x[k] * gain[j]
                        wa[i] += za[i] * a  # eq. 10 along the trace
                        pre += nphi[k] * wa[i]
                else:
                    for k in range(len(x)):
                        wa[k * nu + j] += x[k] * (a * gain[j])  # eq. 10
                        pre += nphi[k] * wa[k * nu + j]
                cache_pre[b, j] = pre
            if failed[b] and actor_decay >= 0:
                actor_trace[b, :] = 0.0
        for i in range(next_obs.shape[1]):
            cache_obs[b, i] = next_obs[b, i]

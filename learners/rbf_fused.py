"""The paper's learner step as one compiled pass over the members: ``learner.kernel: fused``.

The torch kernel streams ~18 full-size [B, K] arrays through memory per step, one op at a
time, and at B = 1 pays ~1.5 µs of dispatch for each of its ~40 ops. Here one loop (numba)
does all of a member's work while its w and w_a are in cache: φ(x') from Σ_d n_d
exponentials, δ (eq. 6), the critic step (eq. 9), the actor step (eq. 10), and then, with
the new weights, V̂(x') and A(x') for the next act; the next act reuses them for every member
whose state was not re-initialised in between. Weights are read and written once per step.

The same equations as :class:`learners.rbf_actor_critic.RBFActorCritic`'s torch kernel, on
numpy views of the same buffers (checkpoints, export and evaluation see one set of
weights), but *not* bit-identical: the sums run in another order and nothing is fused into
one rounding, so trajectories part after a few hundred steps the way two seeds' do.
docs/results/speed.md gives its measured effect on results and on speed.

Needs numba (``pip install 'pinrl[fast]'``); compiled once per machine and cached beside this
file. Only the plain eq. 9–11 with one robot per member run here, as with ``kernel: numpy``.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from tensordict import TensorDictBase

try:
    import numba
except ImportError:  # the config refuses kernel=fused in one line (RBFActorCritic)
    numba = None

FAILURE_MODES = {"zero": 0, "reinit": 1, "next": 2}
"""learner.failure_value → the kernel's code for V̂(x') at a failure."""


def available() -> bool:
    """Whether numba is installed (``pinrl[fast]``)."""
    return numba is not None


def _jit(fn=None, inline: str = "never"):
    """numba.njit with this module's options (cached on disk); the function itself without
    numba. reassoc: sums may be reordered (vectorised); contract: a·b + c may be one rounding."""
    if fn is None:
        return lambda f: _jit(f, inline)
    if numba is None:
        return fn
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
                  penalty, mode, reinit_phi, grid, counts, p, next_phi, store,
                  direction, delta, cache_obs, cache_value, cache_pre):  # fmt: skip
    """φ(x'), δ (eq. 6), w += η δ (φ − γφ') (eq. 9), w_a += η_A δ n φ (eq. 10), in place; then
    V̂(x') and A(x') with the new weights into the cache the next act reads. ``store``: also
    write φ − γφ' into ``direction``."""
    nu, many_reinit = w_a.shape[2], reinit_phi.shape[0] > 1
    for b in range(phi.shape[0]):
        x, nphi, wb = phi[b], next_phi[b], w[b]
        _phi_row(next_obs[b], grid, counts, p, nphi)
        src, g = nphi, gamma  # the direction is φ − g·src
        if failed[b] and mode == 0:  # V̂(x') = 0 at a failure
            src, g = x, 0.0
        elif failed[b] and mode == 1:  # V̂(x') = V̂(re-initial state)
            src = reinit_phi[b if many_reinit else 0]
        dot = 0.0
        for k in range(len(x)):
            dot += (x[k] - g * src[k]) * wb[k]
        d = reward[b] - penalty * failed[b] - dot  # eq. 6
        delta[b] = d
        step = d if math.isfinite(d) else 0.0  # a diverged row moves no weight
        c, v = critic_lr * step, 0.0
        for k in range(len(x)):
            e = x[k] - g * src[k]
            if store:
                direction[b, k] = e
            wb[k] += c * e  # eq. 9
            v += nphi[k] * wb[k]
        cache_value[b] = v
        for j in range(nu):
            a, pre = actor_lr * step * noise[b, j], 0.0
            for k in range(len(x)):
                w_a[b, k, j] += x[k] * a  # eq. 10
                pre += nphi[k] * w_a[b, k, j]
            cache_pre[b, j] = pre
        for i in range(next_obs.shape[1]):
            cache_obs[b, i] = next_obs[b, i]


class FusedKernel:
    """The two compiled passes of one learner, with the buffers they hand each other.

    φ lives in two [B, K] buffers that swap each step: the update writes φ(x') into the one
    the next act hands out as φ(x), while this step's φ(x) stays readable in the other until
    the step after (the trainer reads ``features`` and ``td_direction`` in the same step).
    """

    def __init__(self, learner):
        feats, b = learner.features, learner.critic_weight.shape[0]
        centres = feats.axis_centres.numpy()
        pad = feats.axis_pad
        self.counts = (
            np.full(len(centres), centres.shape[1], np.int64)
            if pad is None
            else (~pad).sum(-1).numpy().astype(np.int64)
        )
        d, n_max = centres.shape  # padded slots are each axis's tail: the kept features are
        # the row-major grid of the real counts, the order _phi_row expands them in
        size = feats.size.numpy()
        alpha = size * (centres[:, 1] - centres[:, 0])  # s·h: the grid step in units of 1/s
        self.grid = np.stack((centres[:, 0], size, alpha, np.exp(-2.0 * alpha**2)), axis=1)
        self.p = np.empty((d, n_max))
        k, nu = feats.num_features, learner.actor_weight.shape[-1]
        self.phi = [torch.zeros(b, k, dtype=torch.float64) for _ in range(2)]
        self.direction = [torch.zeros(b, k, dtype=torch.float64) for _ in range(2)]
        self.phi_np, self.direction_np = (
            [x.numpy() for x in self.phi],
            [x.numpy() for x in self.direction],
        )
        self.turn = 0
        self.cache_obs = np.zeros((b, d))
        self.cache_value, self.cache_pre = np.zeros(b), np.zeros((b, nu))
        self.cached_for = None  # the versions of w and w_a the cache was computed with
        self._weight_views = None
        c = learner.cfg  # the constants, as the types the passes were compiled for
        self.sigma0, self.v_max, self.floor = (
            float(c.sigma0),
            float(learner.v_max),
            float(c.sigma_floor),
        )
        self.u_max, self.clip, self.gamma = float(c.u_max), bool(c.clip_action), float(c.gamma)
        self.critic_lr, self.actor_lr = float(c.critic_lr), float(c.actor_lr)
        self.penalty, self.mode = float(c.failure_penalty), FAILURE_MODES[c.failure_value]
        self._compile(learner)

    def _compile(self, learner) -> None:
        """Compile both passes for these argument types (or load them from numba's cache) now,
        at set-up, not in the loop's first step: called on zero members, they do nothing."""
        d, k, nu = self.grid.shape[0], self.phi_np[0].shape[1], learner.actor_weight.shape[-1]
        rows, vec = np.zeros((0, d)), np.zeros(0)
        phi, w_a, u = np.zeros((0, k)), np.zeros((0, k, nu)), np.zeros((0, nu))
        act_kernel(rows, False, rows, vec, u, phi, phi, w_a, u, self.sigma0, self.v_max,
                   self.floor, self.u_max, self.clip, self.grid, self.counts,
                   self.p, vec, vec, u)  # fmt: skip
        update_kernel(phi, rows, vec, np.zeros(0, bool), u, phi, w_a, self.gamma,
                      self.critic_lr, self.actor_lr, self.penalty, self.mode,
                      learner.reinit_features.numpy(), self.grid, self.counts,
                      self.p, phi, True, phi, vec, rows, vec, u)  # fmt: skip

    def _views(self, learner) -> tuple:
        """(w, w_a, their numpy views, the re-initial φ's), made again only if the learner's
        buffers were replaced; a new w or w_a also voids the cached V̂(x') and A(x')."""
        buffers, views = learner._buffers, self._weight_views
        w, w_a = buffers["critic_weight"], buffers["actor_weight"]
        if views is None or views[0] is not w or views[1] is not w_a:
            views = (w, w_a, w.numpy(), w_a.numpy(), buffers["reinit_features"].numpy())
            self._weight_views, self.cached_for = views, None
        return views

    def act(self, learner, td: TensorDictBase) -> None:
        """Eq. 11 and the keys the torch kernel writes: features, state_value, noise_std,
        noise, action (each a new tensor, but ``features``: valid until the next update)."""
        obs = td["observation"]
        w, w_a, w_np, w_a_np, _ = self._views(learner)
        cached = self.cached_for == (w._version, w_a._version)  # nothing else wrote them
        n = learner.noise.next()
        b, nu = w_np.shape[0], w_a_np.shape[-1]
        value, sigma, u = np.empty(b), np.empty(b), np.empty((b, nu))
        act_kernel(obs.numpy(), cached, self.cache_obs, self.cache_value, self.cache_pre,
                   self.phi_np[self.turn], w_np, w_a_np, n.numpy(), self.sigma0, self.v_max,
                   self.floor, self.u_max, self.clip, self.grid, self.counts,
                   self.p, value, sigma, u)  # fmt: skip
        u = torch.from_numpy(u)
        if learner.prior is not None:  # the learned part is added to the LQR's torque
            u = u + learner.prior(obs)
        value, sigma = torch.from_numpy(value), torch.from_numpy(sigma)
        for key, x in (("features", self.phi[self.turn]), ("state_value", value),
                       ("noise_std", sigma), ("noise", n), ("action", u)):  # fmt: skip
            td.set(key, x)

    def update(self, learner, td: TensorDictBase) -> None:
        """Eq. 6, 9 and 10 in place; writes ``td_error``, and ``td_direction`` = φ − γφ' if
        the learner's ``wants_td_direction``."""
        nxt, turn = td["next"], self.turn
        w, w_a, w_np, w_a_np, reinit_phi = self._views(learner)
        failed = nxt["terminated"].numpy().reshape(-1)
        delta, store = np.empty(len(failed)), learner.wants_td_direction
        update_kernel(td["features"].numpy(), nxt["observation"].numpy(),
                      nxt["reward"].numpy().reshape(-1), failed, td["noise"].numpy(), w_np,
                      w_a_np, self.gamma, self.critic_lr, self.actor_lr, self.penalty,
                      self.mode, reinit_phi, self.grid, self.counts, self.p,
                      self.phi_np[1 - turn], store, self.direction_np[turn], delta,
                      self.cache_obs, self.cache_value, self.cache_pre)  # fmt: skip
        self.cached_for = (w._version, w_a._version)
        self.turn = 1 - turn
        td.set("td_error", torch.from_numpy(delta))
        if store:
            td.set("td_direction", self.direction[turn])

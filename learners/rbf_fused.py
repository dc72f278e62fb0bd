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
file. Every switch of the torch kernel runs here (normalized η, traces, the tanh gradient),
with one robot per member.
"""

from __future__ import annotations

from importlib.util import find_spec

import numpy as np
import torch
from tensordict import TensorDictBase

FAILURE_MODES = {"zero": 0, "reinit": 1, "next": 2}
"""learner.failure_value → the kernel's code for V̂(x') at a failure."""


def available() -> bool:
    """Whether numba is installed (``pinrl[fast]``); checked without importing it."""
    return find_spec("numba") is not None


class FusedKernel:
    """The two compiled passes of one learner, with the buffers they hand each other.

    φ lives in two [B, K] buffers that swap each step: the update writes φ(x') into the one
    the next act hands out as φ(x), while this step's φ(x) stays readable in the other until
    the step after (the trainer reads ``features`` and ``td_direction`` in the same step).
    """

    def __init__(self, learner):
        from learners import rbf_fused_kernels  # numba's import: only for a fused learner

        self.k = rbf_fused_kernels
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
        self.phi_np = [x.numpy() for x in self.phi]
        self.direction: list[torch.Tensor] | None = None  # φ − γφ', two like φ, when recorded
        self._unwritten = np.zeros((0, k))  # the update's direction argument when not recorded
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
        self.switches = (  # the update's last arguments: normalized η, γλ of the critic trace,
            bool(c.critic_lr_normalized),  # γλ_A of the actor's (< 0: none), the tanh gradient
            float(c.gamma * c.critic_trace) if c.critic_trace else -1.0,
            float(c.gamma * c.actor_trace) if c.actor_trace else -1.0,
            bool(c.actor_tanh_gradient),
            float(c.u_max),
        )
        self._compile(learner)

    def _compile(self, learner) -> None:
        """Compile both passes for these argument types (or load them from numba's cache) now,
        at set-up, not in the loop's first step: called on zero members, they do nothing."""
        d, k, nu = self.grid.shape[0], self.phi_np[0].shape[1], learner.actor_weight.shape[-1]
        rows, vec = np.zeros((0, d)), np.zeros(0)
        phi, w_a, u = np.zeros((0, k)), np.zeros((0, k, nu)), np.zeros((0, nu))
        self.k.act_kernel(rows, False, rows, vec, u, phi, phi, w_a, u, self.sigma0, self.v_max,
                   self.floor, self.u_max, self.clip, self.grid, self.counts,
                   self.p, vec, vec, u)  # fmt: skip
        self.k.update_kernel(phi, rows, vec, np.zeros(0, bool), u, phi, phi, self.gamma,
                             self.critic_lr, self.actor_lr, self.penalty, self.mode,
                             learner.reinit_features.numpy(), self.grid, self.counts, self.p,
                             phi, True, phi, vec, rows, vec, u, phi, phi,
                             *self.switches)  # fmt: skip

    def _views(self, learner) -> tuple:
        """(w, w_a, their numpy views, the re-initial φ's, w_a as [B, K·nu], the critic and
        actor traces as [B, K·…] or empty), made again only if the learner's buffers were
        replaced; a new w or w_a voids the cached V̂(x') and A(x')."""
        buffers, views = learner._buffers, self._weight_views
        w, w_a = buffers["critic_weight"], buffers["actor_weight"]
        if views is None or views[0] is not w or views[1] is not w_a:
            w_a_np = w_a.numpy()  # [B, K, nu], and for the update [B, K·nu], both views
            flat = w_a_np.reshape(len(w_a_np), -1)
            traces = [buffers.get(name) for name in ("critic_trace", "actor_trace")]
            traces = [np.zeros((0, 0)) if t is None else t.numpy().reshape(len(t), -1)
                      for t in traces]  # fmt: skip
            views = (w, w_a, w.numpy(), w_a_np, buffers["reinit_features"].numpy(), flat, *traces)
            self._weight_views, self.cached_for = views, None
        return views

    def act(self, learner, td: TensorDictBase) -> None:
        """Eq. 11 and the keys the torch kernel writes: features, state_value, noise_std,
        noise, action (each a new tensor, but ``features``: valid until the next update)."""
        obs = td["observation"]
        w, w_a, w_np, w_a_np = self._views(learner)[:4]
        cached = self.cached_for == (w._version, w_a._version)  # nothing else wrote them
        n = learner.noise.next()
        b, nu = w_np.shape[0], w_a_np.shape[-1]
        value, sigma, u = np.empty(b), np.empty(b), np.empty((b, nu))
        self.k.act_kernel(obs.numpy(), cached, self.cache_obs, self.cache_value, self.cache_pre,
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
        w, w_a, w_np, _, reinit_phi, w_a_flat, critic_trace, actor_trace = self._views(learner)
        failed = nxt["terminated"].numpy().reshape(-1)
        delta, store = np.empty(len(failed)), learner.wants_td_direction
        if store and self.direction is None:  # allocated only for a run that records it
            self.direction = [torch.zeros_like(x) for x in self.phi]
        direction = self.direction[turn] if store else None
        self.k.update_kernel(td["features"].numpy(), nxt["observation"].numpy(),
                             nxt["reward"].numpy().reshape(-1), failed, td["noise"].numpy(),
                             w_np, w_a_flat, self.gamma, self.critic_lr, self.actor_lr,
                             self.penalty, self.mode, reinit_phi, self.grid, self.counts, self.p,
                             self.phi_np[1 - turn], store,
                             direction.numpy() if store else self._unwritten, delta,
                             self.cache_obs, self.cache_value, self.cache_pre, critic_trace,
                             actor_trace, *self.switches)  # fmt: skip
        self.cached_for = (w._version, w_a._version)
        self.turn = 1 - turn
        td.set("td_error", torch.from_numpy(delta))
        if store:
            td.set("td_direction", direction)

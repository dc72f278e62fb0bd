"""The paper's learner step as one compiled pass over the members: ``learner.kernel: fused``.

The torch kernel streams ~18 full-size [B, K] arrays through memory per step, one op at a
time, and at B = 1 pays ~1.5 µs of dispatch for each of its ~40 ops. Here one loop (C,
``learners/_rbf_fused.c``) does all of a member's work while its w and w_a are in cache:
φ(x') from Σ_d n_d exponentials, δ (eq. 6), the critic step (eq. 9), the actor step
(eq. 10), and then, with the new weights, V̂(x') and A(x') for the next act; the next act
reuses them for every member whose state was not re-initialised in between. Weights are read
and written once per step.

The same equations as :class:`learners.rbf_actor_critic.RBFActorCritic`'s torch kernel, on
the same buffers (checkpoints, export and evaluation see one set of weights), but *not*
bit-identical: the sums run in another order, so trajectories part after a few hundred steps
the way two seeds' do. docs/results/speed.md gives its measured effect on results and speed.

The C extension is built with the package (a C compiler at ``pip install``); loading it costs
about a millisecond. Every switch of the torch kernel runs here (normalized η, traces, the
tanh gradient), with one robot per member.
"""

from __future__ import annotations

import ctypes
from importlib import import_module

import numpy as np
import torch
from tensordict import TensorDictBase

from learners import rbf_fused_kernels

FAILURE_MODES = {"zero": 0, "reinit": 1, "next": 2}
"""learner.failure_value → the kernel's code for V̂(x') at a failure."""


def available() -> bool:
    """Whether the compiled extension is installed (built by ``pip install`` with a C compiler)."""
    return rbf_fused_kernels.available()


def _ptr(x: torch.Tensor, keep: list, numel: int, what: str, dtype=torch.float64) -> int:
    """The address of x as a contiguous ``dtype`` tensor (x itself when it is one) of ``numel``
    numbers, which the C passes read without bounds: any other size is refused. A copy is
    appended to ``keep``, so that it lives until the call that reads the address."""
    if x.numel() != numel:
        raise ValueError(
            f"the RBF learner's C passes: {what} holds {x.numel()} numbers; this learner's "
            f"{numel} (its batch of members, one robot each)"
        )
    if x.dtype != dtype or not x.is_contiguous():
        x = x.to(dtype).contiguous()
        keep.append(x)
    return x.data_ptr()


class FusedKernel:
    """The two compiled passes of one learner, with the buffers they hand each other.

    φ lives in two [B, K] buffers that swap each step: the update writes φ(x') into the one
    the next act hands out as φ(x), while this step's φ(x) stays readable in the other until
    the step after (the trainer reads ``features`` and ``td_direction`` in the same step).
    """

    def __init__(self, learner):
        self.lib = rbf_fused_kernels.load()
        self.passes = import_module(rbf_fused_kernels.EXTENSION)  # act, update: FASTCALL
        feats, b = learner.features, learner.critic_weight.shape[0]
        centres = feats.axis_centres.numpy()
        pad = feats.axis_pad
        counts = (
            np.full(len(centres), centres.shape[1], np.int64)
            if pad is None
            else (~pad).sum(-1).numpy().astype(np.int64)
        )
        d, n_max = centres.shape  # padded slots are each axis's tail: the kept features are
        # the row-major grid of the real counts, the order phi_row expands them in
        size = feats.size.numpy()
        alpha = size * (centres[:, 1] - centres[:, 0])  # s·h: the grid step in units of 1/s
        grid = np.stack((centres[:, 0], size, alpha, np.exp(-2.0 * alpha**2)), axis=1)
        k, nu = feats.num_features, learner.actor_weight.shape[-1]
        self.phi = [torch.zeros(b, k, dtype=torch.float64) for _ in range(2)]
        self.direction: list[torch.Tensor] | None = None  # φ − γφ', two like φ, when recorded
        self.turn = 0
        self.cached_for = None  # the versions of w and w_a the cache was computed with
        self._weights = None  # the learner's buffers the kernel's pointers were taken from
        self._reinit = None  # (the re-initial φ's buffer, its version, the copy the kernel reads)
        c = learner.cfg
        # the C kernel's own arrays: alive as long as this object (the struct points into them)
        self._own = {
            "grid": np.ascontiguousarray(grid), "counts": counts, "p": np.empty((d, n_max)),
            "cache_obs": np.zeros((b, d)), "cache_value": np.zeros(b),
            "cache_pre": np.zeros((b, nu)), "gain": np.empty(nu),
        }  # fmt: skip
        self.kernel = rbf_fused_kernels.Kernel(
            **{name: x.ctypes.data for name, x in self._own.items()},
            b=b, d=d, k=k, nu=nu, n_max=n_max, clip=bool(c.clip_action),
            mode=FAILURE_MODES[c.failure_value], normalized=bool(c.critic_lr_normalized),
            tanh_gradient=bool(c.actor_tanh_gradient), sigma0=float(c.sigma0),
            v_max=float(learner.v_max), floor_=float(c.sigma_floor), u_max=float(c.u_max),
            gamma=float(c.gamma), critic_lr=float(c.critic_lr), actor_lr=float(c.actor_lr),
            penalty=float(c.failure_penalty),
            # γλ of the critic trace, γλ_A of the actor's (< 0: none)
            critic_decay=float(c.gamma * c.critic_trace) if c.critic_trace else -1.0,
            actor_decay=float(c.gamma * c.actor_trace) if c.actor_trace else -1.0,
            alpha=1.0 / learner.v_max,  # as noise_std's
        )  # fmt: skip
        self._ref = ctypes.byref(self.kernel)
        self._address = ctypes.addressof(self.kernel)

    def _bind(self, learner) -> tuple[torch.Tensor, torch.Tensor]:
        """(w, w_a), the kernel pointing at them, the traces and the re-initial φ's: pointed
        again only if the learner's buffers were replaced (which voids the cached V̂(x') and
        A(x')) or, for the re-initial φ's, written (the kernel reads a contiguous copy)."""
        buffers, kern, bound = learner._buffers, self.kernel, self._weights
        w, w_a = buffers["critic_weight"], buffers["actor_weight"]
        traces = buffers.get("critic_trace"), buffers.get("actor_trace")
        if (bound is None or w is not bound[0] or w_a is not bound[1] or traces[0] is not bound[2]
                or traces[1] is not bound[3]):  # fmt: skip
            now = (w, w_a, *traces)
            for x in now:  # written in place by the kernel: they must be its layout
                if x is not None and not (x.is_contiguous() and x.dtype == torch.float64):
                    raise ValueError("the RBF learner's C passes need contiguous float64 weights")
            kern.w, kern.w_a = w.data_ptr(), w_a.data_ptr()
            kern.critic_trace, kern.actor_trace = (None if x is None else x.data_ptr()
                                                   for x in traces)  # fmt: skip
            self._weights, self.cached_for = now, None
        reinit, held = buffers["reinit_features"], self._reinit
        if held is None or held[0] is not reinit or held[1] != reinit._version:
            copy = reinit.contiguous().clone()
            self._reinit = (reinit, reinit._version, copy)
            kern.reinit_phi, kern.reinit_rows = copy.data_ptr(), len(copy)
        return w, w_a

    def act(self, learner, td: TensorDictBase) -> None:
        """Eq. 11 and the keys the torch kernel writes: features, state_value, noise_std,
        noise, action (each a new tensor, but ``features``: valid until the next update)."""
        obs = td["observation"]
        w, w_a = self._bind(learner)
        cached = self.cached_for == (w._version, w_a._version)  # nothing else wrote them
        n, kern, keep = learner.noise.next(), self.kernel, []
        b, d, nu = kern.b, kern.d, kern.nu
        # numpy's allocation and a view: half of torch.empty's cost under inference mode
        value, sigma = torch.from_numpy(np.empty(b)), torch.from_numpy(np.empty(b))
        u = torch.from_numpy(np.empty((b, nu)))
        phi = self.phi[self.turn]
        x, noise = _ptr(obs, keep, b * d, "observation"), _ptr(n, keep, b * nu, "noise")
        self.passes.act(self._address, x, cached, phi.data_ptr(), noise, value.data_ptr(),
                        sigma.data_ptr(), u.data_ptr())  # fmt: skip
        if learner.prior is not None:  # the learned part is added to the LQR's torque
            u = u + learner.prior(obs)
        td.update({"features": phi, "state_value": value, "noise_std": sigma, "noise": n,
                   "action": u})  # fmt: skip

    def update(self, learner, td: TensorDictBase) -> None:
        """Eq. 6, 9 and 10 in place; writes ``td_error``, and ``td_direction`` = φ − γφ' if
        the learner's ``wants_td_direction``."""
        nxt, turn = td["next"], self.turn
        w, w_a = self._bind(learner)
        store = learner.wants_td_direction
        if store and self.direction is None:  # allocated only for a run that records it
            self.direction = [torch.zeros_like(x) for x in self.phi]
        direction = self.direction[turn] if store else None
        kern, keep = self.kernel, []
        b = kern.b
        delta = torch.from_numpy(np.empty(b))
        args = (_ptr(td["features"], keep, b * kern.k, "features"),
                _ptr(nxt["observation"], keep, b * kern.d, "next observation"),
                _ptr(nxt["reward"], keep, b, "reward"),
                _ptr(nxt["terminated"], keep, b, "terminated", torch.bool),
                _ptr(td["noise"], keep, b * kern.nu, "noise"))  # fmt: skip
        self.passes.update(self._address, *args, self.phi[1 - turn].data_ptr(), store,
                           direction.data_ptr() if store else None, delta.data_ptr())  # fmt: skip
        self.cached_for = (w._version, w_a._version)
        self.turn = 1 - turn
        td.set("td_error", delta)
        if store:
            td.set("td_direction", direction)

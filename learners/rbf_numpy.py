"""The paper's learner step in numpy: ``learner.kernel: numpy`` for small batches.

At B = 1 a torch op costs ~1.5 µs of dispatch whatever its size, and the paper's step is ~40
of them; numpy's per-call cost is a third of that. This kernel computes the same equations
as :class:`learners.rbf_actor_critic.RBFActorCritic`'s torch kernel, on numpy views of the
same buffers (so checkpoints, export and evaluation see one set of weights). It is *not*
bit-identical: torch fuses some multiply-adds (``addcmul``, ``rsub``) into one rounding and
its ``tanh`` rounds differently, so trajectories part after a few hundred steps the way two
seeds' do. docs/results/speed.md gives its measured effect on results and on speed.

Only the plain eq. 9–11 run here (one robot per member, no traces, no normalized or tanh
steps); the config refuses the rest in one line.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase


def act(learner, td: TensorDictBase) -> None:
    """u = u_max·tanh(A(x)) + σ·n (eq. 11) with σ from V̂(x) (sec. I-C), in numpy."""
    cfg = learner.cfg
    obs = td["observation"]
    features = learner._features(obs, lambda x: _phi(learner, x))
    phi = features.numpy()
    w, w_a = _weights(learner)
    value = (phi * w).sum(-1)  # V̂ = φᵀw (eq. 2)
    pre = (phi[:, :, None] * w_a).sum(1)  # A = φᵀw_a
    sigma = cfg.sigma0 * np.minimum(np.maximum(1.0 - value / learner.v_max, cfg.sigma_floor), 1.0)
    n = learner.noise.next()
    u = cfg.u_max * np.tanh(pre) + sigma[:, None] * n.numpy()  # eq. 11
    if cfg.clip_action:
        u = np.minimum(np.maximum(u, -cfg.u_max), cfg.u_max)
    u = torch.from_numpy(u)
    if learner.prior is not None:  # the learned part is added to the LQR's torque
        u = u + learner.prior(obs)
    td.set("features", features)
    td.set("state_value", torch.from_numpy(value))
    td.set("noise_std", torch.from_numpy(sigma))
    td.set("noise", n)
    td.set("action", u)


def update(learner, td: TensorDictBase) -> None:
    """δ (eq. 6), the critic step (eq. 9) and the actor step (eq. 10), in numpy, in place."""
    cfg = learner.cfg
    phi = td["features"].numpy()
    nxt = td["next"]
    failed = nxt["terminated"].numpy().reshape(-1)
    reward = nxt["reward"].numpy().reshape(-1)
    if cfg.failure_penalty:
        reward = reward - cfg.failure_penalty * failed
    next_obs = nxt["observation"]
    cached = _phi(learner, next_obs)
    learner.__dict__["_cached"] = (next_obs, cached)  # φ(x'), reused by the next act
    next_phi = cached.numpy()
    if cfg.failure_value == "zero":  # V̂(x') = 0 at a failure
        next_phi = np.where(failed[:, None], 0.0, next_phi)
    elif cfg.failure_value == "reinit":
        next_phi = np.where(failed[:, None], learner.reinit_features.numpy(), next_phi)
    direction = phi - cfg.gamma * next_phi
    w, w_a = _weights(learner)
    delta = reward - (direction * w).sum(-1)  # eq. 6
    step = np.where(np.isfinite(delta), delta, 0.0)  # a diverged row moves no weight
    w += (cfg.critic_lr * step)[:, None] * direction  # eq. 9
    n = td["noise"].numpy()
    w_a += phi[:, :, None] * ((cfg.actor_lr * step)[:, None] * n)[:, None, :]  # eq. 10
    td.set("td_error", torch.from_numpy(delta))
    td.set("td_direction", torch.from_numpy(direction))


def _weights(learner) -> tuple[np.ndarray, np.ndarray]:
    """numpy views of w and w_a, made again only if a buffer was replaced."""
    buffers, cached = learner._buffers, learner.__dict__.get("_numpy_weights")
    if (
        cached is None
        or cached[0] is not buffers["critic_weight"]
        or cached[1] is not buffers["actor_weight"]
    ):
        w, w_a = buffers["critic_weight"], buffers["actor_weight"]
        cached = learner.__dict__["_numpy_weights"] = (w, w_a, w.numpy(), w_a.numpy())
    return cached[2], cached[3]


def _phi(learner, x: torch.Tensor) -> torch.Tensor:
    """φ(x) by the numpy kernel (numpy's own sums), as a tensor sharing its memory."""
    return torch.from_numpy(learner.features.numpy_forward(x.numpy(), torch_sums=False))

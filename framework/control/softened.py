"""A softened LQR: u = u_eq + clip(−diag(g) K δx, ±c), the LQR's correction scaled and clipped.

On a foot that can tip (robot=leg_stand) the LQR of the welded leg saturates its ankle and knee
and alternates their sign from one period to the next, which unloads the foot
(docs/guides/contact.md). Scaling its correction by g < 1 per actuator and clipping it to ±c
keeps its direction and softens it. ``learner=lqr`` takes it as ``gain_scale`` and
``correction_clip``; a residual learner (``action_offset: lqr``) as ``prior_gain_scale`` and
``prior_clip``, so that it adds its action to the softened law.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from framework.errors import ConfigError


def check_positive(field: str, value: list[float] | None, nu: int | None = None) -> None:
    """Refuse (ConfigError naming ``field``) a list that is not ``nu`` finite numbers > 0."""
    if value is None:
        return
    allowed = "finite numbers > 0, one per actuator, or null"
    if nu is not None:
        allowed = f"a list of {nu} finite numbers > 0 (one per actuator), or null"
    try:
        numbers = [float(x) for x in value]
    except (TypeError, ValueError):
        raise ConfigError(field, value, allowed) from None
    if not numbers or not all(math.isfinite(x) and x > 0 for x in numbers):
        raise ConfigError(field, list(value), allowed)
    if nu is not None and len(numbers) != nu:
        raise ConfigError(field, list(value), allowed)


def check_prior(cfg, prefix: str = "learner") -> None:
    """A residual learner's ``prior_gain_scale`` and ``prior_clip``: null unless its
    ``action_offset`` is lqr, else finite numbers > 0 (their count is checked at bind)."""
    for name in ("prior_gain_scale", "prior_clip"):
        value = getattr(cfg, name)
        if value is not None and cfg.action_offset != "lqr":
            raise ConfigError(f"{prefix}.{name}", list(value),
                              f"null unless {prefix}.action_offset=lqr")  # fmt: skip
        check_positive(f"{prefix}.{name}", value)


def softened_gain(k: np.ndarray, scale: list[float] | None, field: str) -> np.ndarray:
    """diag(g) K [nu, d] for g = ``scale`` (one entry > 0 per row of K); K itself for None."""
    check_positive(field, scale, k.shape[0])
    return k if scale is None else np.asarray(scale, dtype=float)[:, None] * k


def correction_bound(clip: list[float] | None, nu: int, field: str) -> torch.Tensor | None:
    """c [nu] (N·m, > 0) the correction is clipped to, as float64; None for no clip."""
    check_positive(field, clip, nu)
    return None if clip is None else torch.tensor([float(x) for x in clip], dtype=torch.float64)


def clipped(correction: torch.Tensor, bound: torch.Tensor | None) -> torch.Tensor:
    """clip(correction, ±c) [..., nu]; the correction itself when c is None."""
    if bound is None:
        return correction
    return torch.maximum(torch.minimum(correction, bound), -bound)


def fit_softened(env, lqr, q0: torch.Tensor, v0: torch.Tensor, seconds: float,
                 population: int = 16, iterations: int = 8, seed: int = 0,
                 log=None) -> dict:  # fmt: skip
    """g and c of the softened LQR that hold the most of the starts (q0, v0) [S, ·] for
    ``seconds``, by the cross-entropy method (Rubinstein 1999) on the closed loop of ``env``.

    ``lqr``: a bound ``learner=lqr`` whose gain K (unscaled, unclipped) is softened. Each
    iteration draws ``population`` (log g, c) from N(μ, σ²) (the first is μ), runs them all as
    one batch from every start and moves μ, σ to the fifth that holds the most (smoothing
    0.7). Starts at g = 1 and c = the effort limit. Returns the best draw's g, c and fraction
    held, the plain LQR's fraction on the same starts, and each iteration's best.
    """
    from framework.control.closed_loops import evaluation_env
    from framework.control.rollout import closed_loop

    nu, s = lqr.gain.shape[0], len(q0)
    steps = round(seconds / env.dt)
    limit = env.tau_max.expand(nu)

    def held(params: torch.Tensor) -> torch.Tensor:  # [P, 2 nu] (log g, c) → [P] fraction held
        p = len(params)
        g, c = params[:, :nu].exp().repeat_interleave(s, 0), params[:, nu:].repeat_interleave(s, 0)

        def controller(obs: torch.Tensor) -> torch.Tensor:  # the plain law's correction, softened
            u_eq, correction = lqr.correction(obs)
            return u_eq + clipped(g * correction, c)

        out = closed_loop(evaluation_env(env, p * s), controller, q0.repeat(p, 1),
                          v0.repeat(p, 1), steps, record=False)  # fmt: skip
        return (out.first_failure < 0).double().reshape(p, s).mean(1)

    gen = torch.Generator().manual_seed(seed)
    mu = torch.cat((torch.zeros(nu, dtype=torch.float64), limit))
    sd = torch.cat((torch.full((nu,), 0.4, dtype=torch.float64), 0.3 * limit))
    plain = float(held(torch.cat((torch.zeros(nu), 1e3 * limit))[None].double())[0])
    best, history = (-1.0, mu), []
    for _ in range(iterations):
        x = mu + sd * torch.randn(population, 2 * nu, generator=gen, dtype=torch.float64)
        x[0] = mu
        x[:, nu:] = torch.maximum(x[:, nu:], 0.02 * limit)
        f = held(x)
        order = f.argsort(descending=True)
        elite = x[order[: max(2, population // 5)]]
        mu, sd = 0.3 * mu + 0.7 * elite.mean(0), 0.3 * sd + 0.7 * elite.std(0)
        if f[order[0]] > best[0]:
            best = (float(f[order[0]]), x[order[0]].clone())
        history.append(float(f[order[0]]))
        if log is not None:
            log(f"iteration {len(history)}: best {history[-1]:.3f} of {s} starts "
                f"(the LQR {plain:.3f})")  # fmt: skip
    return {
        "gain_scale": best[1][:nu].exp().tolist(),
        "correction_clip": best[1][nu:].tolist(),
        "held": best[0],
        "held_lqr": plain,
        "starts": s,
        "history": history,
    }

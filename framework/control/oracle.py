"""A bound from below on what any controller can hold: the cross-entropy method per test start.

The basin of a learned controller is compared with the LQR's; but how many of the box's starts
can any controller hold? For each test start, the cross-entropy method (CEM; Rubinstein 1999)
searches a correction δ to the reference controller over the first ``horizon`` seconds,

    u_t = clip(u_ref(x_t) + δ_{⌊t / segment⌋}),   δ_k ∈ [−u_max, u_max]^nu, k < K,

after which the reference acts alone. Each iteration draws ``population`` corrections per start
from N(μ, σ²) (the first is μ itself), runs them all as one batch for ``horizon`` + ``catch``
seconds and ranks them by cost = (a failure: 10⁴ + the steps it came short) + ‖δx_end / h‖²,
δx_end the offset from the equilibrium at the end and h the box's half-widths; μ and σ move to
the ``elite`` best. The best correction found is then run for the evaluation's whole horizon:
a start it holds is one some controller holds. The fraction held (``basin_oracle``) is thus a
bound from below on the box's feasible fraction, found by search, not a proof of the rest's
infeasibility. Sampled: every draw from one generator seeded by ``seed``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from framework.configuration import ConfigurationSpace
from framework.control.closed_loops import evaluation_env
from framework.control.horizon import check_horizon
from framework.control.linearize import state_offset
from framework.control.reference import reference_controller
from framework.control.rollout import Controller
from framework.env import PinocchioEnv
from framework.evaluation_starts import test_starts
from framework.plant_dynamics import Plants
from framework.starts import equilibrium_state

FAILED_COST = 1e4
"""The cost of a correction whose robot failed, plus the steps it came short."""


@dataclass
class OracleConfig:
    """The search of :func:`oracle_basin`."""

    horizon: float = 0.5
    """Seconds over which the correction acts."""
    segments: int = 5
    """K pieces of the correction, each held for horizon / K."""
    catch: float = 1.0
    """Seconds the reference runs alone after it, within the cost."""
    population: int = 64
    """Corrections drawn per start and iteration."""
    iterations: int = 6
    elite: int = 6
    """The best corrections μ and σ move to (at least 2, at most the population)."""
    init_std: float = 0.3
    """σ at the first iteration, as a fraction of u_max."""
    smoothing: float = 0.7
    """μ ← (1 − s) μ + s · mean(elite); likewise σ."""
    seed: int = 0


def _rollout(env: PinocchioEnv, reference, q, v, delta, segment: int, steps: int, space, x_eq):
    """Run every robot with u = clip(u_ref(x) + δ_k) for the correction's steps, then the
    reference alone to ``steps``: (first failure step or −1 [N], end offset [N, 2 nv])."""
    n = len(q)
    first = torch.full((n,), -1, dtype=torch.long)
    k_max = delta.shape[1]
    with torch.no_grad():
        for t in range(steps):
            u = torch.as_tensor(reference(env.observe(q, v)), dtype=torch.float64).reshape(n, -1)
            k = t // segment
            if k < k_max:
                u = u + delta[:, k]
            u = torch.maximum(torch.minimum(u, env.tau_max), -env.tau_max)
            q2, v2, _, failed = env.transition(q, v, u, reward=False)
            failed = failed | env.diverged(v, u, q2, v2)
            first = torch.where(failed & (first < 0), t, first)
            stop = (first >= 0)[:, None]
            q, v = torch.where(stop, q, q2), torch.where(stop, v, v2)
    return first, state_offset(space, torch.cat((q, v), -1), x_eq)


def oracle_basin(env_src: PinocchioEnv, eval_cfg, cfg: OracleConfig,
                 plants: Callable[[int], Plants] | None = None,
                 around: tuple[str, Controller] | None = None) -> dict:  # fmt: skip
    """CEM from every box start of ``eval_cfg``'s test starts (module doc): the summary fields
    ``basin_oracle``, its reference's basin on the same starts and the search's settings.
    ``plants(n)``: the plants of n robots (a perturbed plant the search knows); None: the model.
    ``around``: (name, controller) the corrections are added to (a learned member's policy);
    None: the robot's model-based reference."""
    robot, dt = env_src.robot, env_src.dt
    name, reference = around or reference_controller(robot, dt)
    if reference is None:
        raise ValueError(f"{robot.cfg.name} has no reference controller to correct")
    starts = test_starts(eval_cfg, robot)
    box = torch.nonzero(starts.in_box).reshape(-1)
    q0, v0 = starts.q[box], starts.v[box]
    s, p, nu = len(box), cfg.population, env_src.nu
    segment = max(1, round(cfg.horizon / cfg.segments / dt))
    short = segment * cfg.segments + round(cfg.catch / dt)
    full = check_horizon(eval_cfg.seconds, robot, dt)
    space = ConfigurationSpace(robot.model)
    x_eq = torch.cat(equilibrium_state(robot))
    half = (starts.box_high - starts.box_low) / 2
    half = torch.where(half > 0, half, torch.ones_like(half))
    u_max = env_src.tau_max
    g = torch.Generator().manual_seed(cfg.seed)
    mu = torch.zeros(s, cfg.segments, nu, dtype=torch.float64)
    sigma = torch.full_like(mu, 1.0) * (cfg.init_std * u_max)
    best_cost = torch.full((s,), float("inf"), dtype=torch.float64)
    best = mu.clone()
    env = evaluation_env(env_src, s * p, None if plants is None else plants(s * p))
    qs, vs = q0.repeat_interleave(p, 0), v0.repeat_interleave(p, 0)
    for _ in range(cfg.iterations):
        eps = torch.randn(s, p, cfg.segments, nu, generator=g, dtype=torch.float64)
        eps[:, 0] = 0.0  # the mean itself
        delta = torch.maximum(torch.minimum(mu[:, None] + sigma[:, None] * eps, u_max), -u_max)
        first, end = _rollout(env, reference, qs, vs, delta.reshape(s * p, cfg.segments, nu),
                              segment, short, space, x_eq)  # fmt: skip
        failed = first >= 0
        cost = torch.where(failed, FAILED_COST + (short - first).double(), 0.0)
        cost = (cost + ((end / half) ** 2).sum(-1)).reshape(s, p)
        order = cost.argsort(1)
        top = order[:, : max(2, min(cfg.elite, p))]
        elite = torch.gather(delta, 1, top[:, :, None, None].expand(-1, -1, cfg.segments, nu))
        a = cfg.smoothing
        mu = (1 - a) * mu + a * elite.mean(1)
        sigma = (1 - a) * sigma + a * elite.std(1)
        lowest = cost.gather(1, order[:, :1])[:, 0]
        better = lowest < best_cost
        best[better] = delta[better, order[better, 0]]
        best_cost = torch.minimum(best_cost, lowest)
    check = evaluation_env(env_src, 2 * s, None if plants is None else plants(2 * s))
    # ^ the best correction, and the reference alone
    deltas = torch.cat((best, torch.zeros_like(best)))
    first, _ = _rollout(check, reference, q0.repeat(2, 1), v0.repeat(2, 1), deltas, segment,
                        full, space, x_eq)  # fmt: skip
    held = first < 0  # where δ = 0 (the reference alone, a draw of each iteration) holds, so may
    held = held[:s] | held[s:]  # the oracle: the better of the two controllers at each start
    return {"basin_oracle": held.double().mean().item(),
            f"basin_oracle_{name}": (first[s:] < 0).double().mean().item(),
            "oracle_starts": s, "oracle_seconds": full * dt, "oracle_around": name,
            "oracle": {k: getattr(cfg, k) for k in cfg.__dataclass_fields__}}  # fmt: skip

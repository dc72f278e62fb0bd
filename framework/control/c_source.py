"""The C99 pieces every exported controller shares: exact double literals, the header.

:class:`ExportInfo` says where a controller came from and what its inputs and outputs mean;
:func:`c_header` writes ``pinrl_policy.h`` from it. The exporters (``export.py`` for the RBF
learner, ``export_mlp.py`` for MLP and PPO actors) write the matching ``pinrl_policy.c``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class ExportInfo:
    """What the exported files say about their origin and their input."""

    run_dir: str
    checkpoint_sha256: str
    robot: str
    learner: str
    seed: int
    member: int
    num_seeds: int
    dt: float
    obs_names: list[str]
    obs_units: list[str]
    action_names: list[str]
    action_units: list[str]
    obs_is_q_v: bool
    effort_limit: list[float]


def c_double(x: float) -> str:
    """A C double literal that reads back as exactly ``x`` (``%.17g``)."""
    if not math.isfinite(x):
        raise ValueError(f"cannot export the non-finite weight {x}")
    s = f"{x:.17g}"
    return s if any(ch in s for ch in ".eE") else s + ".0"


def c_rows(rows: list[list[float]], indent: str = "    ") -> str:
    """Rows of a C initializer, one ``{…}`` per row."""
    return ",\n".join(f"{indent}{{{', '.join(c_double(x) for x in row)}}}" for row in rows)


def c_header(info: ExportInfo, d: int, nu: int, limits: list[float], doc: str, extra: str = ""):
    """(``pinrl_policy.h``, the C signature) for a policy of ``d`` inputs and ``nu`` torques.

    ``doc`` is the header's lines (each `` *   …``) saying how u is computed from x.
    """
    scalar = nu == 1
    signature = (
        "double pinrl_policy(const double *obs)"
        if scalar
        else "void pinrl_policy(const double *obs, double *torque)"
    )
    obs_doc = "\n".join(
        f" *   obs[{i}] = {n} [{u}]" for i, (n, u) in enumerate(zip(info.obs_names, info.obs_units))
    )
    act_doc = "\n".join(
        f" *   {'return value' if scalar else f'torque[{i}]'} = {n} [{u}], "
        f"|.| <= {c_double(float(limits[i]))}"
        for i, (n, u) in enumerate(zip(info.action_names, info.action_units))
    )
    what = (
        "x = (q, v): joint positions, then joint velocities"
        if info.obs_is_q_v
        else f"x = the {info.robot} plugin's observation(q, v)"
    )
    header = f"""\
/* pinrl_policy.h -- a learned controller exported by pinrl-export; do not edit.
 *
 * {signature};
 *
 * Deterministic torque of the trained actor (no exploration noise, no learning):
{doc}
 *
 * Input: obs[{d}] (doubles, finite), {what}:
{obs_doc}
 * Output ({nu} value{"s" if nu > 1 else ""}):
{act_doc}
 * Call it once per control period, dt = {c_double(info.dt)} s, holding the torque in between
 * (the period it was trained with). It is reentrant: no global state is written.
 *
 * Origin: robot {info.robot}, learner {info.learner}, seed {info.seed}
 *   (batch member {info.member} of {info.num_seeds}),
 *   run directory {info.run_dir},
 *   checkpoint.pt sha256 {info.checkpoint_sha256}.
 */
#ifndef PINRL_POLICY_H
#define PINRL_POLICY_H

#ifdef __cplusplus
extern "C" {{
#endif

#define PINRL_OBS_DIM {d}
#define PINRL_ACTION_DIM {nu}
{extra}
{signature};

#ifdef __cplusplus
}}
#endif

#endif /* PINRL_POLICY_H */
"""
    return header, signature

"""One member's deterministic MLP actor as a module and as C99 (``pinrl-export``).

u = clip(τ_off + u_max ⊙ tanh(A((x − x_c)/s)), ±limit), A an MLP with the learner's
activation between layers: the learner's deterministic ``policy`` (eq. 11 without noise). A
residual on the LQR (``action_offset: lqr``) adds the prior u_eq − K(x − x_eq) in place of τ_off.
The ``export_policy`` of ``mlp_actor_critic`` and of ``ppo`` return it.
"""

from __future__ import annotations

import torch
from torch import nn

from framework.control.c_source import c_double, c_header, c_rows
from framework.errors import ConfigError
from framework.learner import ExportedPolicy

C_ACTIVATIONS = {
    "tanh": "tanh(h)",
    "relu": "(h > 0.0 ? h : 0.0)",
    "elu": "(h > 0.0 ? h : exp(h) - 1.0)",
    "silu": "h / (1.0 + exp(-h))",
    "softplus": "(h > 20.0 ? h : log(1.0 + exp(h)))",  # torch's softplus threshold
}
"""The hidden-layer activations in C: the formulas of :meth:`MLPPolicy._act`."""


class MLPPolicy(ExportedPolicy):
    """One member's deterministic MLP actor, float64, obs [N, d] → torque [N, nu].

    The activations are written in elementary operations (exp, log, where), which TorchScript,
    ONNX (float64 in onnxruntime) and the C export all have.
    """

    def __init__(self, weights, biases, activation: str, center, scale, offset, u_max, limit,
                 prior=None):  # fmt: skip
        """``prior``: the LQR law (K [nu, d], x_eq [d]) a residual adds, ``offset`` its u_eq."""
        super().__init__()
        f64 = torch.float64
        self.layers = nn.ModuleList()
        for w, b in zip(weights, biases):
            w = torch.as_tensor(w, dtype=f64)
            layer = nn.Linear(w.shape[0], w.shape[1], dtype=f64)
            layer.weight.data.copy_(w.T)
            layer.bias.data.copy_(torch.as_tensor(b, dtype=f64).reshape(-1))
            layer.requires_grad_(False)
            self.layers.append(layer)
        for name, value in (("center", center), ("scale", scale), ("offset", offset),
                            ("u_max", u_max), ("limit", limit)):  # fmt: skip
            self.register_buffer(name, torch.as_tensor(value, dtype=f64).clone())
        self.has_prior = prior is not None
        d, nu = len(self.center), len(self.offset)
        gain, x_eq = prior if self.has_prior else (torch.zeros(nu, d), torch.zeros(d))
        self.register_buffer("gain", torch.as_tensor(gain, dtype=f64).clone())  # 0: no prior
        self.register_buffer("x_eq", torch.as_tensor(x_eq, dtype=f64).clone())
        self.activation = activation
        self.last = len(self.layers) - 1

    def _act(self, h: torch.Tensor) -> torch.Tensor:
        if self.activation == "tanh":
            return torch.tanh(h)
        if self.activation == "relu":
            return torch.where(h > 0, h, torch.zeros_like(h))
        if self.activation == "elu":
            return torch.where(h > 0, h, torch.exp(torch.clamp(h, max=0.0)) - 1.0)
        if self.activation == "silu":
            return h / (1.0 + torch.exp(-h))
        return torch.where(h > 20.0, h, torch.log(1.0 + torch.exp(torch.clamp(h, max=20.0))))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Torque [N, nu] for obs [N, d]."""
        h = (obs - self.center) / self.scale
        for i, layer in enumerate(self.layers):
            h = layer(h)
            if i < self.last:
                h = self._act(h)
        offset = self.offset - (obs - self.x_eq) @ self.gain.T  # u_LQR(x) = u_eq − K(x − x_eq)
        u = offset + self.u_max * torch.tanh(h)
        return torch.maximum(torch.minimum(u, self.limit), -self.limit)

    def example_obs(self) -> torch.Tensor:
        """A few observations around the centre, for tracing and export-time checks."""
        g = torch.Generator().manual_seed(0)
        noise = torch.randn(8, self.center.shape[0], generator=g, dtype=torch.float64)
        return self.center + self.scale * noise

    def c_sources(self, info) -> dict[str, str]:
        """``pinrl_policy.h`` and ``pinrl_policy.c`` (C99, only ``<math.h>``)."""
        d, nu = self.center.shape[0], self.offset.shape[0]
        weights = [layer.weight.T for layer in self.layers]
        biases = [layer.bias for layer in self.layers]
        widths = [w.shape[1] for w in weights]
        base = "offset - K (obs - x_eq)" if self.has_prior else "offset"
        doc = (
            f" *   u = clip({base} + u_max * tanh(A((x - center) / scale)), -limit, limit),\n"
            f" *   A an MLP {' -> '.join(map(str, [d, *widths]))} with {self.activation} between"
            " layers."
        )
        header, signature = c_header(info, d, nu, self.limit.tolist(), doc)
        vec = lambda t: ", ".join(c_double(x) for x in t.tolist())  # noqa: E731
        blocks, body = [], []
        for i, (w, b) in enumerate(zip(weights, biases)):
            n_in, n_out = w.shape
            blocks.append(
                f"static const double w{i}[{n_in}][{n_out}] = {{\n{c_rows(w.tolist())}\n}};\n"
                f"static const double b{i}[{n_out}] = {{{vec(b)}}};"
            )
            src, dst = ("x" if i == 0 else f"h{i - 1}"), f"h{i}"
            act = C_ACTIVATIONS[self.activation] if i < len(widths) - 1 else "h"
            body.append(
                f"    double {dst}[{n_out}];\n"
                f"    for (j = 0; j < {n_out}; ++j) {{\n"
                f"        double h = b{i}[j];\n"
                f"        for (k = 0; k < {n_in}; ++k) {{\n"
                f"            h += {src}[k] * w{i}[k][j];\n"
                f"        }}\n"
                f"        {dst}[j] = {act};\n"
                f"    }}"
            )
        last = f"h{len(widths) - 1}"
        nl = "\n"
        prior_arrays = ""
        row = "0" if nu == 1 else "j"
        pad = "    " if nu == 1 else "        "
        prior_sum = ""
        if self.has_prior:  # u_eq − K(x − x_eq), summed into base
            prior_arrays = (
                f"static const double x_eq[{d}] = {{{vec(self.x_eq)}}};\n"
                f"static const double gain[{nu}][{d}] = {{\n{c_rows(self.gain.tolist())}\n}};\n"
            )
            prior_sum = (
                f"{pad}for (k = 0; k < {d}; ++k) {{\n"
                f"{pad}    base -= gain[{row}][k] * (obs[k] - x_eq[k]);\n"
                f"{pad}}}\n"
            )
        if nu == 1:
            out = (
                "    double base = offset[0];\n"
                f"{prior_sum}"
                f"    return clip(base + u_max[0] * tanh({last}[0]), limit[0]);"
            )
        else:
            out = (
                f"    for (j = 0; j < {nu}; ++j) {{\n"
                "        double base = offset[j];\n"
                f"{prior_sum}"
                f"        torque[j] = clip(base + u_max[j] * tanh({last}[j]), limit[j]);\n"
                "    }"
            )
        source = f"""\
/* pinrl_policy.c -- generated by pinrl-export from
 *   {info.run_dir} (seed {info.seed}, member {info.member}); do not edit.
 * Build: cc -std=c99 -O2 -c pinrl_policy.c, link with -lm. See pinrl_policy.h.
 */
#include <math.h>

#include "pinrl_policy.h"

static const double center[{d}] = {{{vec(self.center)}}};
static const double scale[{d}] = {{{vec(self.scale)}}};
static const double offset[{nu}] = {{{vec(self.offset)}}};
static const double u_max[{nu}] = {{{vec(self.u_max)}}};
static const double limit[{nu}] = {{{vec(self.limit)}}};
{prior_arrays}
/* layer l: h_l = act(h_(l-1) w_l + b_l); the last layer has no activation */
{nl.join(blocks)}

static double clip(double u, double bound)
{{
    return u > bound ? bound : (u < -bound ? -bound : u);
}}

{signature}
{{
    double x[{d}];
    int j, k;
    for (j = 0; j < {d}; ++j) {{
        x[j] = (obs[j] - center[j]) / scale[j];
    }}
{nl.join(body)}
{out}
}}
"""
        return {"pinrl_policy.h": header, "pinrl_policy.c": source}


def member_policy(net, member: int, nu: int, center, scale, offset, u_max, limit,
                  prior=None) -> MLPPolicy:  # fmt: skip
    """The :class:`MLPPolicy` of member ``member`` of a ``BatchedMLP`` ``net`` (its first ``nu``
    outputs); ``prior``: the residual's ``LQROffset``, whose u_eq then replaces ``offset``."""
    weights = [w[member].detach()[:, :nu] if i == len(net.weights) - 1 else w[member].detach()
               for i, w in enumerate(net.weights)]  # fmt: skip
    biases = [b[member, 0].detach() for b in net.biases]
    biases[-1] = biases[-1][:nu]
    if prior is not None and not prior.space.vector_space:
        allowed = "none or equilibrium to export on a robot whose q is not a vector space"
        raise ConfigError("learner.action_offset", "lqr", allowed)  # δx needs q ⊖ q_eq
    if prior is not None and prior.robot.command_box() is not None:  # a set point found by IK
        raise ConfigError(
            "learner.action_offset",
            "lqr",
            "none or equilibrium to export a "
            "task with commands (its LQR set point is solved per command)",
        )
    if prior is not None and prior.bound is not None:  # the C policy has no clipped prior
        raise ConfigError("learner.prior_clip", prior.bound.tolist(), "null to export")
    law = None if prior is None else (prior.gain, prior.x_eq)  # gain: diag(g) K where scaled
    offset = offset if prior is None else prior.u_eq
    return MLPPolicy(weights, biases, net.activation, center, scale, offset, u_max, limit, law)

"""The learner plugin API: what the trainer needs from an online actor-critic learner.

A learner is an ``nn.Module`` holding the weights of all B members (leading batch
dimension) and reading/writing TorchRL keys of one TensorDict with batch size [B]:

- :meth:`Learner.act` reads ``observation``; writes ``action``, ``noise``,
  ``state_value`` and ``noise_std``;
- :meth:`Learner.update` reads those plus ``("next", "observation")``,
  ``("next", "reward")`` and ``("next", "terminated")`` and learns from the
  transition; writes ``td_error``.

Learners register with ``@LEARNERS.register("<name>")`` or the ``pinrl.learners``
entry-point group, and declare a config dataclass whose ``name`` is that key.
:meth:`Learner.export_policy` returns an :class:`ExportedPolicy`, what ``pinrl-export`` writes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDictBase
from torch import nn

from framework.errors import ConfigError
from framework.registry import Registry

LEARNERS: Registry[type[Learner]] = Registry("learner", "pinrl.learners", "learners")


def trajectory_ends(nxt: TensorDictBase, failed: torch.Tensor) -> torch.Tensor:
    """Bool [B]: the rows whose trajectory ends at this transition, a failure or a time
    limit's truncation (``("next", "truncated")``, absent without one); the robot starts
    again either way, so an eligibility trace is cut at both."""
    truncated = nxt.get("truncated", None)
    return failed if truncated is None else failed | truncated.reshape(failed.shape)


@dataclass
class LearnerConfig:
    """Fields every learner config has."""

    name: str = "???"
    """Registry key of the learner plugin (the Hydra option name)."""


@dataclass
class EnvInfo:
    """What a learner is told about the env it drives."""

    batch_size: int
    obs_dim: int
    action_dim: int
    action_max: torch.Tensor
    """Torque bound [action_dim] of the robot's actuators."""
    reinit_observation: torch.Tensor
    """x [B·K, obs_dim] each robot is put back to after a failure (the fixed re-initial state)."""
    dt: float
    seeds: list[int]
    """Seed of each member: member i uses ``seed + i``."""
    num_envs: int = 1
    """K robots per member: act/update see B·K rows, row b·K + j is member b's robot j."""
    steps: int = 0
    """Control steps the run takes (sim_time / dt); 0 if not known."""
    obs_centre: torch.Tensor | None = None
    """[obs_dim] the equilibrium's observation (:func:`framework.starts.observation_scale`)."""
    obs_scale: torch.Tensor | None = None
    """[obs_dim] the start box's half-widths in observation space (1 where it spans nothing)."""


class ExportedPolicy(nn.Module):
    """One member's deterministic controller, standalone and float64: ``forward`` maps obs
    [N, d] to torque [N, nu]. TorchScript and ONNX export it as it is.

    Hooks ``pinrl-export`` calls, each with a default: :meth:`c_sources` (``--format c``) and
    :meth:`example_obs` (the states the export is checked at).
    """

    def c_sources(self, info) -> dict[str, str]:
        """{file name: text} of the controller as C99, for ``info``, an
        :class:`framework.control.c_source.ExportInfo` (the export's origin and units; helpers
        in the same module). Default: NotImplementedError, there is no C form."""
        raise NotImplementedError(f"{type(self).__name__} has no C form")

    def example_obs(self) -> torch.Tensor | None:
        """Observations [N, d] the export is checked at; None (the default): the run's
        re-initial state and 8 points around it."""
        return None


class Learner(nn.Module):
    """Base class of learner plugins: implement :meth:`act` and :meth:`update`.

    Every other hook the framework calls is declared below with a default: :meth:`bind`,
    :meth:`policy` (evaluation, animation), :meth:`export_policy` (``pinrl-export``),
    :meth:`closed_loop_eigenvalues` (``pinrl-linearize``), :meth:`learning_curves`, and the
    attributes ``pools_envs``, ``without_autograd``, ``linear_feedback``, ``v_max``, ``gamma``.
    """

    config_class: type[LearnerConfig] = LearnerConfig
    pools_envs: bool = False
    """True if act/update handle K > 1 robots per member (``num_envs``); others refuse it."""
    without_autograd: bool = False
    """True if act/update never differentiate: the trainer then runs its loop under
    ``torch.inference_mode`` (~20 % less per-op cost at B = 1 than ``no_grad``)."""
    linear_feedback: bool = False
    """True if the learner is a fixed linear law u = u_eq − K δx (``learner=lqr``): once bound it
    has ``gain`` K [nu, 2 nv] and :meth:`closed_loop_eigenvalues`, which pinrl-linearize prints."""

    def __init__(self, cfg: LearnerConfig, env: EnvInfo):
        super().__init__()
        self.cfg, self.env_info = cfg, env
        if env.num_envs > 1 and not self.pools_envs:
            name = getattr(cfg, "name", type(self).__name__)
            allowed = f"1 for learner={name} (it learns from one robot per member)"
            raise ConfigError("num_envs", env.num_envs, allowed)

    v_max: float | None = None
    """The largest value V̂ can reach (1/(1 − γ) for rewards in [0, 1]); None if not defined.
    Recorded in summary.json."""

    gamma: float | None = None
    """The critic's discount factor γ; None if the learner has none. With ``log.td_gram_every``
    and a learner that writes ``features`` and ``td_direction`` (ψ = φ(x) − γφ(x')), the trainer
    records E[ψψᵀ] (:mod:`framework.diagnostics`)."""

    wants_td_direction: bool = True
    """Whether the trainer reads ``td_direction``; it sets this from ``log.td_gram_every``
    before its loop, and a learner may skip writing the key when it is False."""

    def bind(self, env) -> Learner:
        """Called once with the built env before the loop: read what the learner needs from the
        robot (its equilibrium, its LQR law, its start box). Default: nothing."""
        return self

    def act(self, td: TensorDictBase) -> TensorDictBase:
        """Write ``action`` (and the learner's signals) for ``observation``."""
        raise NotImplementedError

    def update(self, td: TensorDictBase) -> TensorDictBase:
        """Learn from the transition in ``td``; write ``td_error``."""
        raise NotImplementedError

    def policy(self, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic controller: action [B, …, nu] for obs [B, …, d], no noise.

        Row b (and everything under it) is evaluated with member b's weights, so
        ``obs [B, S, d]`` gives each member's action at S states at once: the evaluation
        (:mod:`framework.control.evaluation`), animation and export use it. A learner
        without one raises NotImplementedError and is trained but not evaluated.
        """
        raise NotImplementedError(f"learner {self.cfg.name!r} has no deterministic policy(obs)")

    def export_policy(self, member: int, limit: torch.Tensor) -> ExportedPolicy:
        """Member ``member``'s deterministic controller, torque within ±``limit`` [nu] (the
        robot's effort limit): what ``pinrl-export`` writes (``--format c`` needs its
        :meth:`~ExportedPolicy.c_sources`). Raise :class:`~framework.errors.ConfigError` for a
        configuration that cannot be exported. Default: the learner is not exportable."""
        raise NotImplementedError(f"learner {self.cfg.name!r} has no export_policy")

    def closed_loop_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the loop a :attr:`linear_feedback` learner's gain closes on the
        robot's linearisation. Default: NotImplementedError, the learner has no fixed gain."""
        raise NotImplementedError(f"learner {self.cfg.name!r} has no fixed linear gain")

    def learning_curves(self) -> dict[str, torch.Tensor]:
        """Signals recorded once per learning update, name → [U, B] (``step``: the control
        step of each update); {} if the learner records none. Drawn as ``fig10_learning.png``."""
        return {}


def make_learner(cfg: LearnerConfig, env: EnvInfo) -> Learner:
    """Instantiate the registered learner named ``cfg.name``."""
    return LEARNERS.get(cfg.name)(cfg, env)

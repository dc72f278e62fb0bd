"""A finished run brought back to life: its env and learner from checkpoint.pt, and closed loops.

Shared by ``pinrl-export`` and ``pinrl-animate``. The run is rebuilt from the config stored
in the checkpoint (the exact TrainConfig it trained with, so later changes to ``conf/``
do not alter it), then the learner's weights are loaded. The learned controller is the
learner's deterministic policy (no exploration noise, no learning), clipped to the
robot's effort limit as the env clips every torque.
"""

from __future__ import annotations

import hashlib
import warnings
from dataclasses import dataclass
from pathlib import Path

import pinocchio as pin
import torch
from omegaconf import OmegaConf

from framework.commands import observed
from framework.config import TrainConfig, to_train_config
from framework.control.rollout import Controller, Trajectory
from framework.control.rollout import closed_loop as control_loop
from framework.env import PinocchioEnv
from framework.errors import ConfigError
from framework.learner import LEARNERS, Learner
from framework.registry import RegistryError
from framework.robot import ROBOTS, Robot
from framework.tools.cli import UsageError

CHECKPOINT = "checkpoint.pt"

Rollout = Trajectory
"""One robot's closed loop (the name the export and animation tools use)."""


@dataclass
class LoadedRun:
    """A run directory's config, rebuilt env and learner (weights loaded)."""

    run_dir: Path
    checkpoint: dict
    checkpoint_sha256: str
    cfg: TrainConfig
    env: PinocchioEnv
    learner: Learner

    @property
    def robot(self) -> Robot:
        """The run's robot plugin."""
        return self.env.robot

    def seed_of(self, member: int) -> int:
        """The seed batch member ``member`` trained with (seed + member)."""
        return self.cfg.seed + member


def config_from_yaml(text: str) -> TrainConfig:
    """The validated TrainConfig of a checkpoint's ``config`` YAML (raises UsageError)."""
    try:
        raw = OmegaConf.create(text)
        robot_cls = ROBOTS.get(raw.robot.name).config_class
        learner_cls = LEARNERS.get(raw.learner.name).config_class
        base = OmegaConf.structured(TrainConfig(robot=robot_cls(), learner=learner_cls()))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # e.g. critic_lr above the stability bound
            return to_train_config(OmegaConf.merge(base, raw))
    except (RegistryError, ConfigError) as exc:
        raise UsageError(f"the run's config cannot be used here: {exc}") from exc
    except Exception as exc:  # a YAML or schema mismatch: report its first line
        first = str(exc).strip().split("\n")[0]
        raise UsageError(f"the run's config cannot be read: {first}") from exc


def load_run(run_dir: str | Path) -> LoadedRun:
    """Rebuild env and learner of ``run_dir`` from its checkpoint.pt (raises UsageError)."""
    from framework.trainer import build

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise UsageError(
            f"run directory {str(run_dir)!r} does not exist; allowed: a directory "
            f"written by pinrl-train (with {CHECKPOINT})"
        )
    path = run_dir / CHECKPOINT
    if not path.is_file():
        raise UsageError(
            f"{str(run_dir)!r} has no {CHECKPOINT}; allowed: a run directory written by pinrl-train"
        )
    from framework.checkpoint import CheckpointError, load_checkpoint

    try:  # the one checkpoint reader: format check, fallback to the previous copy
        ckpt, path = load_checkpoint(run_dir)
        data = path.read_bytes()
    except (CheckpointError, OSError) as exc:
        raise UsageError(f"{exc}; allowed: a run directory written by pinrl-train") from exc
    if not {"learner", "config"} <= set(ckpt):
        raise UsageError(f"{str(path)!r} lacks 'learner' or 'config'; allowed: a pinrl checkpoint")
    cfg = config_from_yaml(ckpt["config"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env, learner = build(cfg)
    try:
        learner.load_state_dict(ckpt["learner"])
    except (RuntimeError, KeyError) as exc:
        first = str(exc).strip().split("\n")[0]
        raise UsageError(f"{str(path)!r} does not fit its own config: {first}") from exc
    learner.eval()
    sha = hashlib.sha256(data).hexdigest()
    return LoadedRun(run_dir.resolve(), ckpt, sha, cfg, env, learner)


def check_member(run: LoadedRun, member: int, option: str = "--member") -> int:
    """``member`` if the run has that batch member (raises UsageError naming ``option``)."""
    b = run.cfg.num_seeds
    if not 0 <= member < b:
        allowed = "0" if b == 1 else f"0 … {b - 1}"
        raise UsageError(f"{option}={member} is invalid; allowed: {allowed} (num_seeds={b})")
    return member


def joint_units(model: pin.Model) -> tuple[list[str], list[str], list[str]]:
    """Units of q [nq], v and τ [nv]: rad, rad/s, N*m (revolute) or m, m/s, N (prismatic); a
    joint with nq ≠ nv names its coordinates by the joint type."""
    q_u, v_u, t_u = [], [], []
    for j in range(1, model.njoints):
        joint = model.joints[j]
        prismatic = "JointModelP" in joint.shortname()
        if joint.nq != joint.nv:  # continuous (cos, sin), spherical or free-flyer coordinates
            q_u += [f"{joint.shortname()} coordinate"] * joint.nq
        for _ in range(joint.nv):
            if joint.nq == joint.nv:
                q_u.append("m" if prismatic else "rad")
            v_u.append("m/s" if prismatic else "rad/s")
            t_u.append("N" if prismatic else "N*m")
    return q_u, v_u, t_u


def torque_limit(run: LoadedRun) -> torch.Tensor:
    """|τ| bound [nu] the env applies: the robot's effort limit."""
    return run.env.tau_max.to(torch.float64)


def member_policy(run: LoadedRun, member: int) -> Controller:
    """The learner's deterministic ``policy`` of one member, clipped to the effort limit.

    obs [N, d] is handed to the learner's own ``policy`` as [B, N, d] (every member sees the
    N states) and member ``member``'s rows are kept, so the reference is the training code
    itself, for any learner with a deterministic policy.
    """
    learner, env = run.learner, run.env
    check_member(run, member)
    b = run.cfg.num_seeds
    try:
        learner.policy(observed(env.robot, env.q_reinit[:b], env.v_reinit[:b]))
    except NotImplementedError as exc:
        raise UsageError(f"{exc}; allowed: a learner with one, e.g. rbf_actor_critic") from exc
    limit = torque_limit(run)

    def policy(obs: torch.Tensor) -> torch.Tensor:
        """Torque [N, nu] of member ``member`` for obs [N, d]."""
        x = torch.as_tensor(obs, dtype=torch.float64).reshape(-1, env.obs_dim)
        with torch.no_grad():
            u = learner.policy(x.expand(b, -1, -1))[member]
        return torch.maximum(torch.minimum(u, limit), -limit)

    return policy


def closed_loop(
    run: LoadedRun,
    controller: Controller,
    seconds: float,
    reinit: bool = True,
    push: tuple[float, torch.Tensor] | None = None,
    after_failure: float | None = None,
) -> Trajectory:
    """Drive one robot from its initial state with ``controller`` for ``seconds`` (no learning).

    A failure re-initialises the robot, as in training, and is recorded. ``push`` = (t, p):
    the generalized impulse p [nv] N·m·s at time t s. ``after_failure`` = s seconds: nothing
    is reset; the loop goes on s seconds past the first failure, without the failure test,
    and ends there (see :func:`framework.control.rollout.closed_loop`).
    """
    src = run.env
    env = PinocchioEnv(src.robot, 1, src.dt, src.integrator, src.substeps)
    steps = max(1, round(seconds / env.dt))
    kick = None if push is None else (round(push[0] / env.dt), push[1])
    past = None if after_failure is None else round(after_failure / env.dt)
    roll = control_loop(env, controller, env.q_init, env.v_init, steps,
                        reinit=reinit and past is None, push=kick, after_failure=past)  # fmt: skip
    return roll.trajectory(0)

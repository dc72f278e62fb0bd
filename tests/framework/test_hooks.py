"""The hooks the framework calls are declared on the base classes, each with its default."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from framework.learner import LEARNERS, EnvInfo, ExportedPolicy, Learner, LearnerConfig
from framework.outputs import write_run
from framework.robot import Robot
from framework.tools import export
from framework.tools.cli import UsageError
from framework.tools.linearize import load
from framework.tools.loaded_run import load_run
from framework.trainer import train
from tests.conftest import train_config

HOOKS = {
    ExportedPolicy: ("c_sources", "example_obs"),
    Learner: ("bind", "policy", "export_policy", "closed_loop_eigenvalues", "learning_curves",
                "pools_envs", "without_autograd", "linear_feedback", "v_max", "gamma"),
    Robot: ("equilibrium", "start_box", "linearizable", "linear_surrogate", "make_dynamics",
              "observation", "task_error", "sensors", "geometry_models"),
}  # fmt: skip
"""The optional hooks of each base class of the plugin API (framework/learner.py, robot.py)."""


@pytest.mark.parametrize("base,hook", [(b, h) for b, hooks in HOOKS.items() for h in hooks])
def test_the_base_class_declares_the_hook_and_its_docstring_names_it(base, hook):
    assert hook in vars(base), f"{base.__name__}.{hook} is not declared"
    assert hook in base.__doc__, f"{base.__name__}'s docstring does not name {hook}"


class Hold(ExportedPolicy):
    """A policy that declares no hook: zero torque."""

    def __init__(self, nu: int):
        super().__init__()
        self.nu = nu

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Zero torque [N, nu]."""
        return torch.zeros(obs.shape[0], self.nu, dtype=torch.float64)


def test_a_policy_that_declares_no_hook_gets_the_defaults():
    assert Hold(1).example_obs() is None
    with pytest.raises(NotImplementedError, match="Hold has no C form"):
        Hold(1).c_sources(None)


def test_a_learner_that_declares_no_hook_gets_the_defaults():
    class Bare(Learner):
        pass

    info = EnvInfo(1, 2, 1, torch.ones(1), torch.zeros(1, 2), 0.01, [0])
    bare = Bare(LearnerConfig(name="bare"), info)
    assert not bare.linear_feedback and not bare.pools_envs
    with pytest.raises(NotImplementedError, match="'bare' has no fixed linear gain"):
        bare.closed_loop_eigenvalues()
    with pytest.raises(NotImplementedError, match="'bare' has no export_policy"):
        bare.export_policy(0, torch.ones(1))


@pytest.mark.parametrize("name", LEARNERS.names())
def test_a_linear_feedback_learner_and_only_one_has_closed_loop_eigenvalues(name):
    cls = LEARNERS.get(name)
    assert cls.linear_feedback == (
        cls.closed_loop_eigenvalues is not Learner.closed_loop_eigenvalues
    )


def test_pinrl_linearize_binds_only_a_linear_feedback_learner():
    assert load(["learner=lqr"])[2].linear_feedback
    assert load(["learner=rbf_actor_critic"])[2] is None


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A 0.1 s LQR run, rebuilt from its checkpoint."""
    path = tmp_path_factory.mktemp("lqr") / "run"
    write_run(train(train_config("learner=lqr", "sim_time=0.1", "log.figures=false")), path,
              {"robot": "pendulum", "learner": "lqr"})  # fmt: skip
    return load_run(path)


def test_pinrl_export_uses_the_declared_defaults(run, tmp_path, monkeypatch):
    monkeypatch.setattr(run.learner, "export_policy", lambda member, limit: Hold(1))
    with pytest.raises(UsageError, match="'s policy has no C form; allowed: --format torchscript"):
        export.export(run, "c", tmp_path / "c")
    assert not (tmp_path / "c").exists()
    checked, write = [], export.write_torchscript

    def write_and_keep(policy, path, x):
        checked.append(x)
        write(policy, path, x)

    monkeypatch.setattr(export, "write_torchscript", write_and_keep)
    export.export(run, "torchscript", tmp_path / "ts")
    assert (tmp_path / "ts" / "policy.pt").is_file()
    x0 = run.learner.env_info.reinit_observation[0].to(torch.float64)
    assert checked[0].shape == (9, 2) and torch.equal(checked[0][0], x0)  # the run's states


def test_pinrl_export_refuses_a_policy_that_is_no_exported_policy(run, tmp_path, monkeypatch):
    monkeypatch.setattr(run.learner, "export_policy", lambda member, limit: nn.Identity())
    with pytest.raises(TypeError, match="export_policy returned Identity, not a framework.learner"):
        export.export(run, "torchscript", tmp_path / "ts")
    assert not (tmp_path / "ts").exists()

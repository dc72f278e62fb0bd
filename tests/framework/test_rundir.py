"""resume=DIR: the run's own overrides come back; repeating them is accepted, changing them not."""

from __future__ import annotations

import pytest

from framework.checkpoint import save_checkpoint
from framework.rundir import RunDirError, resume_argv
from framework.trainer import train
from tests.conftest import train_config

SAVED = ["experiment=paper_pendulum", "seed=3", "sim_time=0.3"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A stopped run: its .hydra/overrides.yaml and a checkpoint, no summary.json."""
    d = tmp_path_factory.mktemp("run")
    (d / ".hydra").mkdir()
    lines = [*SAVED, "log.progress=false"]
    (d / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in lines))
    save_checkpoint(d, train(train_config(*SAVED[1:], "log.figures=false")).final_checkpoint)
    return d


def test_the_same_command_with_resume_appended_is_accepted(run_dir):
    argv = [*SAVED, "log.progress=true", f"hydra.run.dir={run_dir}", f"resume={run_dir}"]
    assert resume_argv(argv) == [
        *SAVED, "log.progress=true", f"resume={run_dir}", f"hydra.run.dir={run_dir}",
    ]  # fmt: skip


def test_a_value_equal_to_the_runs_own_is_accepted(run_dir):
    # learner.gamma=0.8 is the paper's default: it composes to the same config
    out = resume_argv(["learner.gamma=0.8", "robot=pendulum", f"resume={run_dir}"])
    assert out[: len(SAVED)] == SAVED


@pytest.mark.parametrize("change", ["seed=4", "learner.gamma=0.9", "experiment=pendulum_robust",
                                    "learner.nonsense=1"])  # fmt: skip
def test_a_differing_value_is_refused_naming_it(run_dir, change):
    with pytest.raises(RunDirError, match=f"remove {change} "):
        resume_argv([*SAVED[:2], change, f"resume={run_dir}"])

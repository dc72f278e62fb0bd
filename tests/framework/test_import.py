"""Importing pinrl changes nothing; each console script sets the OpenMP policy before torch or
Pinocchio starts; ``pinrl-train --help`` lists only the choices of each group."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_module
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from framework.learner import LEARNERS
from framework.robot import ROBOTS
from framework.tools.cli import explain

ROOT = Path(__file__).parents[2]
PINRL_TRAIN = str(Path(sys.executable).with_name("pinrl-train"))

WATCH_RUNTIMES = """
import importlib, json, os, sys

class Started(BaseException):
    pass

seen = {}

class Watch:
    def find_spec(self, name, path=None, target=None):
        if name in ("torch", "pinocchio"):  # each brings an OpenMP runtime
            seen[name] = os.environ.get("OMP_WAIT_POLICY")
            raise Started
        return None

sys.meta_path.insert(0, Watch())
module, func = sys.argv[1].split(":")
sys.argv = [sys.argv[2], "--help"]
try:
    getattr(importlib.import_module(module), func)()
except (Started, SystemExit):
    pass
print(json.dumps(seen))
"""
"""Run the console script ``module:func`` (argv[1]) as ``<argv[2]> --help`` and print the value
of OMP_WAIT_POLICY when torch or pinocchio is first imported (the import is stopped there)."""


def console_scripts() -> dict[str, str]:
    """pyproject.toml's [project.scripts]: command → ``module:function``."""
    tomllib = pytest.importorskip("tomllib")
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]


def python(*args: str, **env: str) -> str:
    """stdout of ``python *args`` in a copy of this environment without OMP_WAIT_POLICY."""
    clean = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"} | env
    proc = subprocess.run(
        [sys.executable, *args], cwd=ROOT, env=clean, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_importing_pinrl_changes_no_environment_variable():
    code = (
        "import json, os; before = dict(os.environ); import framework, framework.tools.entry; "
        "changed = dict(os.environ) != before; import framework.config; "
        "print(json.dumps([changed, os.environ.get('OMP_WAIT_POLICY')]))"
    )
    assert json.loads(python("-c", code)) == [False, None]


@pytest.mark.parametrize("command", sorted(console_scripts()))
def test_a_console_script_sets_omp_wait_policy_before_torch_or_pinocchio_starts(command):
    target = console_scripts()[command]
    seen = json.loads(python("-c", WATCH_RUNTIMES, target, command))
    assert seen and set(seen.values()) == {"PASSIVE"}, (target, seen)


def test_a_users_own_omp_wait_policy_wins():
    seen = json.loads(python("-c", WATCH_RUNTIMES, console_scripts()["pinrl-train"],
                             "pinrl-train", OMP_WAIT_POLICY="ACTIVE"))  # fmt: skip
    assert set(seen.values()) == {"ACTIVE"}


def test_help_lists_only_the_choices_of_each_group():
    proc = subprocess.run([PINRL_TRAIN, "--help"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    section = proc.stdout.split("== Configuration groups ==")[1].split("== Config ==")[0]
    groups = dict(re.findall(r"^([\w/]+): (.*)$", section, flags=re.M))
    assert sorted(groups) == ["experiment", "learner", "robot"], section
    assert groups["robot"].split(", ") == sorted(ROBOTS.names())
    assert groups["learner"].split(", ") == sorted(LEARNERS.names())


@pytest.mark.parametrize(
    "group,name",
    [
        (p.parent.name, p.stem)
        for d in ("robot", "learner")
        for p in sorted((ROOT / "conf" / d).glob("*.yaml"))
    ],
)
def test_every_group_file_is_checked_against_its_plugins_schema(group, name):
    registry = {"robot": ROBOTS, "learner": LEARNERS}[group]
    with initialize_config_module(config_module="conf", version_base="1.3"):
        cfg = compose("config", overrides=[f"{group}={name}"])
        assert OmegaConf.get_type(cfg[group]) is registry.get(name).config_class
        with pytest.raises(ConfigCompositionException) as refused:
            compose("config", overrides=[f"{group}={name}", f"{group}.not_a_field=1"])
    assert explain(refused.value).startswith(f"{group}.not_a_field is not a config field; ")

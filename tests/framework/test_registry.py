"""Registries: names, unknown names and duplicates."""

from __future__ import annotations

import pytest

from framework.learner import LEARNERS
from framework.registry import Registry, RegistryError
from framework.robot import ROBOTS


def test_in_tree_plugins_are_registered_under_their_module_names():
    assert "pendulum" in ROBOTS.names()
    assert "rbf_actor_critic" in LEARNERS.names()
    assert ROBOTS.get("pendulum").__module__ == "robots.pendulum"


def test_unknown_name_lists_available():
    with pytest.raises(RegistryError, match="robot='nope' is unknown; available: .*pendulum"):
        ROBOTS.get("nope")


def test_duplicate_name_names_both_sources():
    reg: Registry = Registry("robot", "pinrl.tests.none", "robots")

    @reg.register("twin")
    class A:
        pass

    with pytest.raises(RegistryError, match=r"registered twice: by .*A and by .*B"):

        @reg.register("twin")
        class B:
            pass

"""Shared fixtures: robots from the registry and a composed default config."""

from __future__ import annotations

import dataclasses

import pytest

from framework.config import compose_train_config, register_configs
from framework.robot import ROBOTS

register_configs()


def train_config(*overrides: str):
    """The validated TrainConfig for ``overrides`` on top of the default experiment."""
    return compose_train_config(["log.progress=false", *overrides])


@pytest.fixture(params=ROBOTS.names())
def robot_name(request) -> str:
    """Every registered robot, third-party ones included."""
    return request.param


def replace(obj, **changes):
    """dataclasses.replace, re-exported for tests."""
    return dataclasses.replace(obj, **changes)

"""Shared fixtures: robots from the registry and a composed default config."""

from __future__ import annotations

import dataclasses

import pytest
from hydra import compose, initialize_config_module

from framework.config import register_configs, to_train_config
from framework.robot import ROBOTS

register_configs()


def train_config(*overrides: str):
    """The validated TrainConfig for ``overrides`` on top of the default experiment."""
    with initialize_config_module(config_module="conf", version_base="1.3"):
        cfg = compose("config", overrides=["log.progress=false", *overrides])
    return to_train_config(cfg)


@pytest.fixture(params=ROBOTS.names())
def robot_name(request) -> str:
    """Every registered robot, third-party ones included."""
    return request.param


def replace(obj, **changes):
    """dataclasses.replace, re-exported for tests."""
    return dataclasses.replace(obj, **changes)

"""Shared fixtures."""

from __future__ import annotations

import pytest

from wl_envs.robot.params import default_robot_params


@pytest.fixture(scope="session")
def params():
    return default_robot_params()

"""Shared fixtures: the Talos model and a small generated motion, built once per session."""

from __future__ import annotations

import pytest

from sotseq.robots import RobotModel, load_robot
from sotseq.scenarios import generate


@pytest.fixture(scope="session")
def talos() -> RobotModel:
    return load_robot("talos")


@pytest.fixture(scope="session")
def reach_motion():
    """reach-task, seed 0, noiseless (3 s at 200 Hz)."""
    return generate("reach-task", seed=0).motion

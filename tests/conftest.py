"""Shared fixtures: the paper's arm as MuJoCo loads it, and its nominal parameters."""

from __future__ import annotations

import os

import mujoco
import numpy as np
import pytest

os.environ.setdefault("RERUN_ANALYTICS", "0")

from twolink_mj.plant.mjcf import load_model  # noqa: E402
from twolink_mj.plant.params import ArmParams


@pytest.fixture(scope="session")
def model() -> mujoco.MjModel:
    return load_model()


@pytest.fixture(scope="session")
def params(model: mujoco.MjModel) -> ArmParams:
    return ArmParams.from_model(model)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20181001)

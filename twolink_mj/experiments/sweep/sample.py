"""One sample of a sweep, resolved: its plant, controller and run options, and its seed."""

from __future__ import annotations

import dataclasses
from typing import Any

import mujoco
import numpy as np

from twolink_mj.plant.torque_box import TorqueLimits
from twolink_mj.sim.disturbance import Disturbances
from twolink_mj.sim.trajectory import InitialState


@dataclasses.dataclass(frozen=True)
class SampleSetup:
    """Everything one sample's run needs, resolved from the settings and its values."""

    plant: mujoco.MjModel
    controller: Any
    initial: InitialState
    target: tuple[float, float]
    limits: TorqueLimits | None
    disturbances: Disturbances
    control_every: int
    seed: int


def sample_seed(seed: int, sample: int) -> int:
    """The noise seed of one sample: independent of the executor and of the batch."""
    return int(np.random.SeedSequence([int(seed), int(sample)]).generate_state(1)[0])

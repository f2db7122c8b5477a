"""A task's batchable samples in the batch engine (:func:`twolink_mj.sim.batch.simulate_batch`).

The batch engine equals the scalar loop on the same plants and controllers (bit for bit, and a
diverging sample is marked without stopping the others: ``tests/sim/test_batch.py``), so a
sweep's rows do not depend on which of the two ran them.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco

from twolink_mj.experiments.sweep.sample import SampleSetup
from twolink_mj.sim.batch import simulate_batch
from twolink_mj.sim.trajectory import Trajectory


def run_batched(
    setups: Sequence[SampleSetup], *, duration: float, spec: mujoco.MjSpec
) -> list[tuple[Trajectory, str]]:
    """(trajectory, status) of each resolved sample, all in one batch per control period.

    Args:
        setups: the resolved samples.
        duration: simulated time of each [s].
        spec: the MJCF spec their plants were compiled from.
    """
    out: list[tuple[Trajectory, str] | None] = [None] * len(setups)
    for every in sorted({s.control_every for s in setups}):
        idx = [i for i, s in enumerate(setups) if s.control_every == every]
        chosen = [setups[i] for i in idx]
        result = simulate_batch(
            [s.plant for s in chosen],
            [s.controller for s in chosen],
            [s.initial for s in chosen],
            duration=duration,
            target=[s.target for s in chosen],
            control_every=every,
            disturbances=[s.disturbances for s in chosen],
            seeds=[s.seed for s in chosen],
            spec=spec,
        )
        for j, i in enumerate(idx):
            out[i] = (result[j], "diverged" if result.diverged[j] else "complete")
    return [o for o in out if o is not None]

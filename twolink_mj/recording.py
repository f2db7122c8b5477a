"""Logging a run to rerun: bulk time series on the ``sim_time`` timeline.

Everything goes in with ``send_columns`` (one call per entity for the whole run); one
``rr.log`` per step would cost about 200 µs each.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr

from twolink_mj.run_io import atomic_write
from twolink_mj.simulation import Trajectory

APPLICATION_ID = "twolink_mj"
TIMELINE = "sim_time"


def log_trajectory(rec: rr.RecordingStream, traj: Trajectory, *, prefix: str = "") -> None:
    """Log the joint angles, targets, controls and torques of a run as time series."""
    times = [rr.TimeColumn(TIMELINE, duration=traj.t)]
    series = {
        "plots/q/joint1": traj.q[:, 0],
        "plots/q/joint2": traj.q[:, 1],
        "plots/q/target1": traj.q_target[:, 0],
        "plots/q/target2": traj.q_target[:, 1],
        "plots/v/joint1": traj.v[:, 0],
        "plots/v/joint2": traj.v[:, 1],
        "plots/tau/joint1": traj.tau[:, 0],
        "plots/tau/joint2": traj.tau[:, 1],
    }
    for path, values in series.items():
        rr.send_columns(
            f"{prefix}{path}", indexes=times,
            columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)),
            recording=rec,
        )


def write_recording(path: str | Path, traj: Trajectory) -> Path:
    """Write a run to an ``.rrd`` file, atomically."""
    path = Path(path)

    def write(tmp: Path) -> None:
        rec = rr.RecordingStream(APPLICATION_ID)
        rec.save(tmp)
        log_trajectory(rec, traj)
        rec.flush()
        rec.disconnect()

    return atomic_write(path, write)

"""The comparison's recording: every run under ``runs/<maneuver>/tau_<limit>/<controller>/``."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr

from twolink_mj.experiments.compare.runner import CompareRun
from twolink_mj.runs.folder import atomic_write
from twolink_mj.sim.trajectory import Trajectory
from twolink_mj.viz.recording import APPLICATION_ID, TIMELINE, log_trajectory

# The recording keeps one row in this many of each trajectory (10 ms at the MJCF's 1 ms step):
# 128 runs at full rate make a 130 MB file, and 10 ms still resolves every transient here.
RECORDING_STRIDE = 10


def decimated(traj: Trajectory, stride: int) -> Trajectory:
    """Every ``stride``-th row of a trajectory, and its last row, for lighter recordings."""
    if stride <= 1:
        return traj
    take = np.arange(0, traj.n, stride)
    if take[-1] != traj.n - 1:
        take = np.append(take, traj.n - 1)
    return Trajectory.from_arrays(
        {k: v[take] for k, v in traj.arrays().items()},
        timestep=traj.timestep * stride,
        control_every=max(1, traj.control_every // stride),
        complete=traj.complete,
    )


def log_run(rec: rr.RecordingStream, run: CompareRun, *, stride: int = RECORDING_STRIDE) -> None:
    """Log one run under ``runs/<maneuver>/tau_<limit>/<controller>/``.

    The trajectory's series and the applied torques, one row in ``stride``; the controller's
    compute time [µs] and its at-limit and fallback flags at every call, since a 1 ms
    controller's compute-time spikes are what its p99 is made of.
    """
    prefix = f"runs/{run.name}/"
    traj, record = run.trajectory, run.record
    light = decimated(traj, stride)
    log_trajectory(rec, light, prefix=prefix)
    n_calls = min(record.n, (traj.n - 1) // traj.control_every + 1)
    rows = [rr.TimeColumn(TIMELINE, duration=light.t)]
    calls = [rr.TimeColumn(TIMELINE, duration=traj.t[:: traj.control_every][:n_calls])]
    series = [
        ("plots/tau_applied/joint1", rows, light.tau_applied[:, 0]),
        ("plots/tau_applied/joint2", rows, light.tau_applied[:, 1]),
        ("plots/compute_us", calls, 1e6 * record.compute_s[:n_calls]),
        ("plots/at_limit", calls, np.any(record.at_limit[:n_calls], axis=1).astype(float)),
        ("plots/fallback", calls, record.fallback[:n_calls].astype(float)),
    ]
    for path, index, values in series:
        rr.send_columns(
            f"{prefix}{path}",
            indexes=index,
            columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)),
            recording=rec,
        )


def write_compare_recording(
    path: str | Path, runs: Sequence[CompareRun], *, stride: int = RECORDING_STRIDE
) -> Path:
    """All runs in one ``.rrd`` on one timeline, written atomically.

    Args:
        path: the file.
        runs: the comparison's runs.
        stride: trajectory rows kept per logged row (the controller series keep every call).
    """

    def write(tmp: Path) -> None:
        rec = rr.RecordingStream(APPLICATION_ID)
        rec.save(tmp)
        for run in runs:
            log_run(rec, run, stride=stride)
        rec.flush()
        rec.disconnect()

    return atomic_write(Path(path), write)

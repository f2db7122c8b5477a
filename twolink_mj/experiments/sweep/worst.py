"""``worst.rrd``: the worst runs of a sweep, run again in the scalar loop and overlaid for replay.

Each of the K worst runs (diverged first, then the largest total IAE; see
:func:`~twolink_mj.experiments.sweep.summary.badness`) is resolved from its row exactly as the
sweep resolved it, simulated again, and logged under
``worst/<rank>_<controller>_tau<limit>_s<sample>`` with its plant's arm, one colour per run,
on one timeline.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import rerun as rr

from twolink_mj.errors import TwolinkError
from twolink_mj.experiments.catalog.controllers import ControllerEntry
from twolink_mj.experiments.sweep.summary import badness
from twolink_mj.experiments.sweep.task import SweepSettings, run_sample, setup
from twolink_mj.plant.torque_box import TorqueLimits, limit_label
from twolink_mj.runs.folder import atomic_write
from twolink_mj.sim.trajectory import decimated
from twolink_mj.viz.recording import APPLICATION_ID, log_trajectory

WORST = "worst.rrd"
_STRIDE = 10
_COLORS = [(230, 25, 75), (60, 180, 75), (0, 130, 200), (245, 130, 48), (145, 30, 180),
           (70, 240, 240), (240, 50, 230), (128, 128, 0)]  # fmt: skip


def worst_rows(table: pa.Table, k: int) -> list[dict[str, Any]]:
    """The k worst rows that ran (failed setups have nothing to replay)."""
    rows = [r for r in table.to_pylist() if r["status"] != "error"]
    return sorted(rows, key=badness, reverse=True)[:k]


def write_worst(
    path: Path,
    table: pa.Table,
    keys: Sequence[str],
    settings: SweepSettings,
    limits: Sequence[TorqueLimits | None],
    controllers: Mapping[str, ControllerEntry],
    *,
    k: int = 5,
) -> Path | None:
    """Re-run and record the k worst runs; None if there is nothing to record.

    ``controllers``: the sweep's, by the label its rows carry.
    """
    chosen = worst_rows(table, k)
    if not chosen:
        return None
    by_label = {limit_label(lim): lim for lim in limits}

    def write(tmp: Path) -> None:
        rec = rr.RecordingStream(APPLICATION_ID)
        rec.save(tmp)
        for rank, row in enumerate(chosen, start=1):
            values = {key: float(row[key]) for key in keys}
            try:
                entry = controllers[row["controller"]]
                s = setup(settings, entry, by_label[row["limit"]], values, row["sample"])
            except TwolinkError:  # pragma: no cover - the sweep ran it, so it resolves
                continue
            traj, status = run_sample(settings, s)
            name = f"{rank}_{row['controller']}_tau{row['limit']}_s{row['sample']}"
            log_trajectory(
                rec,
                decimated(traj, _STRIDE) if traj.n > _STRIDE else traj,
                prefix=f"worst/{name}",
                model=s.plant,
                label=f"#{rank} {row['controller']} ({status}) ",
                color=_COLORS[(rank - 1) % len(_COLORS)],
            )
        rec.flush()
        rec.disconnect()

    return atomic_write(path, write)

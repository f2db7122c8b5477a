"""A sweep from its spec to ``results.parquet``: the tasks, the executor, resume, progress.

:func:`run_sweep` plans the tasks (every sample × controller × limit, in batches), writes the
plan, skips the tasks whose part is already on disk (a resumed sweep), runs the rest on the
chosen executor, writes each task's part as it finishes, and finally joins the parts into
``results.parquet``. An interrupt (Ctrl-C, SIGTERM turned into KeyboardInterrupt) keeps every
finished part; the same command then resumes.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from twolink_mj.errors import ConfigError
from twolink_mj.experiments.catalog.controllers import (
    CONTROLLERS,
    ControllerEntry,
    controller_entry,
)
from twolink_mj.experiments.sweep.choices import BATCH_SAMPLES as BATCH_SAMPLES
from twolink_mj.experiments.sweep.choices import SCALAR_SAMPLES as SCALAR_SAMPLES
from twolink_mj.experiments.sweep.executors import run_tasks
from twolink_mj.experiments.sweep.space import Axis, sample_table
from twolink_mj.experiments.sweep.store import (
    check_plan,
    done_tasks,
    read_parts,
    write_part,
    write_results,
)
from twolink_mj.experiments.sweep.task import SweepSettings, SweepTask, batchable
from twolink_mj.plant.torque_box import TorqueLimits, limit_label
from twolink_mj.validate import whole


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A whole sweep.

    Attributes:
        axes: the varied keys.
        controllers: the catalogue's entries (built-ins, or users' controllers by spec).
        limits: torque limits, each a separate set of runs (None: unlimited).
        samples: Monte Carlo draws per grid point.
        settings: what every sample shares (maneuver, tuning, plant, seed).
        batch_samples: samples per task of a controller of the batch protocol.
    """

    axes: tuple[Axis, ...]
    controllers: tuple[ControllerEntry, ...]
    limits: tuple[TorqueLimits | None, ...]
    samples: int
    settings: SweepSettings
    batch_samples: int = BATCH_SAMPLES

    def __post_init__(self) -> None:
        if not self.controllers:
            raise ConfigError(
                f"controllers: none given; valid: {', '.join(CONTROLLERS)}", param="controllers"
            )
        object.__setattr__(
            self,
            "controllers",
            tuple(controller_entry(c) if isinstance(c, str) else c for c in self.controllers),
        )
        if not self.limits:
            raise ConfigError(
                "limits: give at least one limit (a number in N m or none)", param="limits"
            )
        if any(a.key == "tau_max" for a in self.axes) and self.limits != (None,):
            given = ",".join(limit_label(lim) for lim in self.limits)
            raise ConfigError(
                f"axis tau_max sets each sample's torque limit, and limits='{given}' would "
                "label its rows with a limit they did not run under: leave the limits out",
                param="axis",
            )
        whole("batch_samples", self.batch_samples)

    def plan(self) -> dict[str, Any]:
        """Everything that decides the results, JSON-ready (the resume check compares it)."""
        s = self.settings
        return {
            "vary": [a.text() for a in self.axes],
            "controllers": [c.name for c in self.controllers],
            **_specs(self.controllers),
            "limits": [limit_label(lim) for lim in self.limits],
            "samples": self.samples,
            "seed": s.seed,
            "maneuver": {
                "name": s.maneuver.name,
                "q0": s.maneuver.q0,
                "q_target": s.maneuver.q_target,
            },
            "compare": s.compare.as_dict(),
            "model_path": s.model_path,
            "gravity": s.gravity,
            "timestep": s.timestep,
            "integrator": s.integrator,
            "control_every": s.control_every,
            "plant": s.plant.as_dict(),
            "disturbances": s.disturbances.as_dict(),
            "batch_samples": self.batch_samples,
        }


@dataclasses.dataclass(frozen=True)
class SweepOutcome:
    """What a sweep produced.

    Attributes:
        table: the results, one row per sample × controller × limit run so far.
        keys: the varied keys.
        n_samples: parameter samples.
        tasks_total: tasks in the plan.
        tasks_done: tasks finished (all of them unless interrupted).
        resumed: tasks found finished on disk at the start.
        wall_s: wall time of this invocation [s].
        complete: every task finished.
        interrupted: a Ctrl-C or SIGTERM stopped it (its finished parts are kept).
    """

    table: pa.Table
    keys: tuple[str, ...]
    n_samples: int
    tasks_total: int
    tasks_done: int
    resumed: int
    wall_s: float
    complete: bool
    interrupted: bool = False


def plan_tasks(spec: SweepSpec) -> tuple[tuple[str, ...], np.ndarray, list[SweepTask]]:
    """(keys, sample values, tasks) of a sweep, in a fixed order."""
    keys, table = sample_table(spec.axes, samples=spec.samples, seed=spec.settings.seed)
    n = table.shape[0]
    batched = {c.name: batchable(c, spec.settings) for c in spec.controllers}
    tasks: list[SweepTask] = []
    for lim in spec.limits:
        for name in spec.controllers:
            size = spec.batch_samples if batched[name.name] else SCALAR_SAMPLES
            for start in range(0, n, size):
                ids = tuple(range(start, min(n, start + size)))
                values = tuple(tuple(float(x) for x in table[i]) for i in ids)
                tasks.append(SweepTask(len(tasks), name, lim, keys, ids, values, spec.settings))
    return keys, table, tasks


def _specs(controllers: Sequence[ControllerEntry]) -> dict[str, Any]:
    """The plan's record of the users' controllers (spec, parameters, source hash)."""
    users = [c.as_dict() for c in controllers if c.spec is not None]
    return {"controller_specs": users} if users else {}


Progress = Callable[[int, int, float], None]


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    executor: str = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Progress | None = None,
    results_dir: str | Path | None = None,
) -> SweepOutcome:
    """Run (or resume) a sweep into ``out``; see the module docstring.

    Args:
        spec: the sweep.
        out: its folder (created by the caller, locked by the caller).
        executor: ``local``, ``processes`` or ``dask``.
        workers: processes of ``processes`` / of a Dask LocalCluster; default one per core.
        scheduler: address of a running Dask scheduler (``dask`` only).
        progress: called with (samples done, samples in total, seconds since start) after
            each task.
        results_dir: where ``results.parquet`` goes (a staging folder); None: ``out``.

    Raises:
        ConfigError: a bad spec, or ``out`` holding another sweep.
    """
    out = Path(out)
    results_dir = None if results_dir is None else Path(results_dir)
    keys, table, tasks = plan_tasks(spec)
    if table.shape[0] == 0:
        raise ConfigError("axes: the sweep has no samples: give at least one", param="axes")
    check_plan(out, spec.plan())
    done = done_tasks(out) & set(range(len(tasks)))
    resumed = len(done)
    todo = [t for t in tasks if t.index not in done]
    total_runs = sum(len(t.samples) for t in tasks)
    count = sum(len(tasks[i].samples) for i in done)
    start = time.perf_counter()
    complete = interrupted = False
    try:
        if progress is not None:
            progress(count, total_runs, 0.0)
        for task, rows in run_tasks(todo, executor=executor, workers=workers, scheduler=scheduler):
            write_part(out, task.index, rows)
            done.add(task.index)
            count += len(task.samples)
            if progress is not None:
                progress(count, total_runs, time.perf_counter() - start)
        complete = True
    except KeyboardInterrupt:
        interrupted = True  # the caller writes the partial outputs, then reports it
    finally:
        finished = sorted(done)
        results = _sorted(read_parts(out, finished), spec)
        if results.num_rows:
            write_results(out if results_dir is None else results_dir, results)
    return SweepOutcome(
        table=results,
        keys=keys,
        n_samples=int(table.shape[0]),
        tasks_total=len(tasks),
        tasks_done=len(finished),
        resumed=resumed,
        wall_s=time.perf_counter() - start,
        complete=complete,
        interrupted=interrupted,
    )


def _sorted(table: pa.Table, spec: SweepSpec) -> pa.Table:
    """Rows by (limit, controller) in the spec's order, then by sample."""
    if table.num_rows == 0:
        return table
    # A row's limit is the one applied: with tau_max varied, the sample's (one limit set).
    limit_rank = {limit_label(lim): i for i, lim in enumerate(spec.limits)}
    ctrl_rank = {c.name: i for i, c in enumerate(spec.controllers)}
    limits = table.column("limit").to_pylist()
    ctrls = table.column("controller").to_pylist()
    samples = table.column("sample").to_pylist()
    order = sorted(
        range(table.num_rows),
        key=lambda i: (limit_rank.get(limits[i], 0), ctrl_rank[ctrls[i]], samples[i]),
    )
    return table.take(pa.array(order))

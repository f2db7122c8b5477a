"""Where a sweep's tasks run: this process, a local process pool, or a Dask cluster.

Every executor takes the same :class:`~twolink_mj.experiments.sweep.task.SweepTask` objects and
yields ``(task, rows)`` as tasks finish, in any order; the caller writes each task's part as it
arrives, so an interrupted sweep keeps what finished. A task's rows do not depend on where it
ran, so every executor gives the same ``results.parquet``.

* ``local``: one task after another in this process;
* ``processes``: a ``concurrent.futures.ProcessPoolExecutor`` of ``workers`` processes;
* ``dask``: ``dask.distributed`` (the ``[dask]`` extra): a running cluster at ``scheduler``
  (``tcp://host:8786``), or a ``LocalCluster`` of ``workers`` single-threaded processes.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
from collections.abc import Iterator, Sequence
from typing import Any

from twolink_mj.errors import ConfigError
from twolink_mj.experiments.pool import default_workers, process_pool, shut_down
from twolink_mj.experiments.sweep.choices import EXECUTORS as EXECUTORS
from twolink_mj.experiments.sweep.task import SweepTask, run_task
from twolink_mj.validate import one_of, whole

Done = tuple[SweepTask, list[dict[str, Any]]]


def check_executor(executor: str, workers: int | None, scheduler: str | None) -> None:
    """Refuse an unknown executor, a bad worker count, or a scheduler without ``dask``.

    Raises:
        ConfigError: naming the parameter and what would be valid.
    """
    one_of("executor", executor, EXECUTORS)
    if workers is not None:
        whole("workers", workers)
    if scheduler is not None and executor != "dask":
        raise ConfigError("scheduler needs executor='dask'", param="scheduler")


def run_tasks(
    tasks: Sequence[SweepTask],
    *,
    executor: str = "local",
    workers: int | None = None,
    scheduler: str | None = None,
) -> Iterator[Done]:
    """Run ``tasks``, yielding each with its rows as it finishes.

    Raises:
        ConfigError: an unknown executor, a bad worker count, ``scheduler`` without ``dask``,
            or ``dask`` without the extra installed or its scheduler unreachable.
    """
    check_executor(executor, workers, scheduler)
    n = int(workers) if workers is not None else default_workers()
    if executor == "local":
        for task in tasks:
            yield task, run_task(task)
    elif executor == "processes":
        yield from _processes(tasks, n)
    else:
        yield from _dask(tasks, n, scheduler)


def _processes(tasks: Sequence[SweepTask], workers: int) -> Iterator[Done]:
    pool = process_pool(min(workers, max(1, len(tasks))))
    finished = False
    try:
        futures = {pool.submit(run_task, t): t for t in tasks}
        for future in concurrent.futures.as_completed(futures):
            yield futures[future], future.result()
        finished = True
    finally:
        # On an interrupt or an error the finished parts are on disk; the rest is dropped.
        shut_down(pool, finished=finished)


def _dask(tasks: Sequence[SweepTask], workers: int, scheduler: str | None) -> Iterator[Done]:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ConfigError(
            "executor 'dask' needs dask.distributed: pip install -e '.[dask]'", param="executor"
        ) from None
    with contextlib.ExitStack() as stack:
        if scheduler is None:
            cluster = stack.enter_context(
                LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                )
            )
            client = stack.enter_context(Client(cluster))
        else:
            try:
                client = stack.enter_context(Client(scheduler, timeout=10))
            except (OSError, TimeoutError) as exc:
                raise ConfigError(
                    f"scheduler {scheduler!r}: no Dask scheduler answered ({exc})",
                    param="scheduler",
                ) from None
        futures = {client.submit(run_task, t, pure=False): t for t in tasks}
        try:
            for future in as_completed(list(futures)):
                yield futures[future], future.result()
        finally:
            client.cancel(list(futures))

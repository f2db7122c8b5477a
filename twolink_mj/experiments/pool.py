"""Process pools for the studies: one worker per core, Ctrl-C left to the parent.

The paper's runs ahead (``paper/ahead.py``) and the sweep's ``processes`` executor
(``sweep/executors.py``) start and stop their pools here, so that both studies treat an
interrupt alike without importing each other.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import os
import signal


def default_workers() -> int:
    """One worker per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def ignore_interrupts() -> None:
    """A worker's initializer: leave Ctrl-C to the parent.

    A terminal's Ctrl-C reaches the whole process group; the parent stops the study and ends
    the workers, which must not print tracebacks meanwhile.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def process_pool(workers: int) -> concurrent.futures.ProcessPoolExecutor:
    """A pool of ``workers`` processes that leave Ctrl-C to this one."""
    return concurrent.futures.ProcessPoolExecutor(
        max_workers=workers, initializer=ignore_interrupts
    )


def shut_down(pool: concurrent.futures.ProcessPoolExecutor, *, finished: bool) -> None:
    """Stop ``pool``; unless ``finished``, drop what has not started and end what is running.

    A running worker would otherwise hold the exit of an interrupted study until it ends.
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=finished, cancel_futures=True)
    if not finished:
        for process in processes:
            with contextlib.suppress(OSError, ValueError, AttributeError):
                process.terminate()
        for process in processes:
            with contextlib.suppress(OSError, ValueError, AttributeError):
                process.join(timeout=5)

"""The reproduction's runs computed ahead, in worker processes, then handed out one by one.

The reproduction runs 28 closed loops that do not depend on each other, about two thirds of its
time; on a machine with more than one core they run side by side here. :class:`RunsAhead`
starts the planned configs in a process pool (the longest first, so that the workers finish
together) and is then called like :func:`~twolink_mj.runs.config.execute`: a planned config
gets the trajectory its worker computed, with the same arithmetic as a run in this process, so
the result is the same to the bit; a config that was not planned, or whose worker failed, is
simply run here, so the plan can never change a result, only how long it takes.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import os
import signal
from collections.abc import Iterable
from types import TracebackType

from twolink_mj.runs.config import RunConfig, RunResult, execute, result_of
from twolink_mj.sim.trajectory import Trajectory


def available_cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def _leave_signals_to_parent() -> None:
    """A worker's initializer: Ctrl-C reaches the whole process group; the parent handles it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _trajectory(config: RunConfig) -> Trajectory:
    return config.simulate(config.load())


def _steps(config: RunConfig) -> float:
    """How long a run takes, roughly: its physics steps [1]."""
    return config.duration / (config.timestep if config.timestep is not None else 1e-3)


class RunsAhead:
    """Runs ``configs`` ahead in up to ``workers`` processes; call it as ``execute``.

    With one core (or ``workers=1``, or fewer than two configs) nothing runs ahead and every
    call runs its config in this process. Use as a context manager: leaving it stops the
    workers, and an interrupt or an error ends those still running.

    Args:
        configs: the runs to start now, the longest first.
        first: those of ``configs`` to start before all others (needed early).
        workers: the most processes [default: the cores this process may use].

    Attributes:
        misses: calls whose config was not run ahead (for tests: a plan that drifted from the
            study runs correctly, only slower).
    """

    def __init__(
        self,
        configs: Iterable[RunConfig],
        *,
        first: Iterable[RunConfig] = (),
        workers: int | None = None,
    ) -> None:
        planned = list(dict.fromkeys(configs))
        n = min(available_cores() if workers is None else workers, len(planned))
        self._futures: dict[RunConfig, concurrent.futures.Future[Trajectory]] = {}
        self._done: dict[RunConfig, RunResult] = {}
        self._pool: concurrent.futures.ProcessPoolExecutor | None = None
        self.misses = 0
        if n < 2:
            return
        self._pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=n, initializer=_leave_signals_to_parent
        )
        early = [c for c in dict.fromkeys(first) if c in planned]
        rest = sorted((c for c in planned if c not in early), key=_steps, reverse=True)
        for config in early + rest:
            self._futures[config] = self._pool.submit(_trajectory, config)

    def __call__(self, config: RunConfig) -> RunResult:
        """The run of ``config``, as :func:`~twolink_mj.runs.config.execute` returns it.

        A config asked for again gets the same result, not a second run (a run is
        deterministic).
        """
        if config in self._done:
            return self._done[config]
        future = self._futures.pop(config, None)
        if future is None:
            self.misses += 1
            result = execute(config)
        else:
            try:
                traj = future.result()
            except Exception:  # BrokenProcessPool included
                # The worker's error (a divergence, say) is raised again here, as a run in
                # this process raises it, with its traceback and partial trajectory intact.
                traj = execute(config).trajectory
            result = result_of(config, config.load(), traj)
        self._done[config] = result
        return result

    def close(self, *, finished: bool = True) -> None:
        """Stop the workers; unless ``finished``, end those still running at once."""
        pool, self._pool = self._pool, None
        self._futures.clear()
        self._done.clear()
        if pool is None:
            return
        processes = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=finished, cancel_futures=True)
        if not finished:
            for process in processes:
                with contextlib.suppress(OSError, ValueError, AttributeError):
                    process.terminate()
            for process in processes:
                with contextlib.suppress(OSError, ValueError, AttributeError):
                    process.join(timeout=5)

    def __enter__(self) -> RunsAhead:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close(finished=exc_type is None)

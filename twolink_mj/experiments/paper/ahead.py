"""The reproduction's runs computed ahead, in worker processes, then handed out one by one.

The reproduction's 27 closed loops do not depend on each other. :class:`RunsAhead` starts
them in a process pool, the longest first, and is called like
:func:`~twolink_mj.runs.config.execute`: a planned config gets the run its worker computed
(same arithmetic, so the same bits); one that was not planned, whose worker failed, or that no
worker has started is run here, so the plan can only change how long it takes.

This process is one of the workers (the pool has one process per core but one): after its own
work (imports, figures, recording) it runs what no worker has started, the config it asks for
or, while a worker finishes that one, the shortest left. Why: docs/performance.md ("Start-up").
"""

from __future__ import annotations

import concurrent.futures
from collections.abc import Iterable
from types import TracebackType

import numpy as np
from numpy.typing import NDArray

from twolink_mj.errors import Interrupted
from twolink_mj.experiments.pool import default_workers, process_pool, shut_down
from twolink_mj.runs.config import RunConfig, RunResult, execute, result_of
from twolink_mj.sim.metrics import RunMetrics
from twolink_mj.sim.trajectory import Trajectory

Array = NDArray[np.float64]
_Parts = tuple[Trajectory, RunMetrics, Array, Array]


def _run(config: RunConfig) -> _Parts:
    """A worker's run of ``config``: trajectory, metrics and ideal loop (all but the model)."""
    model = config.load()
    result = result_of(config, model, config.simulate(model))
    return result.trajectory, result.metrics, result.q_linear, result.qdot_linear


def _steps(config: RunConfig) -> float:
    """How long a run takes, roughly: its physics steps [1]."""
    return config.duration / (config.timestep if config.timestep is not None else 1e-3)


class RunsAhead:
    """Runs ``configs`` ahead in up to ``workers - 1`` processes; call it as ``execute``.

    With one core (or ``workers=1``, or fewer than two configs) nothing runs ahead and every
    call runs its config in this process. Use as a context manager: leaving it stops the
    workers, and an interrupt or an error ends those still running.

    Args:
        configs: the runs to start now, the longest first.
        first: those of ``configs`` to start before all others (needed early).
        workers: the most processes that run configs, this one included [default: the cores
            this process may use].

    Attributes:
        misses: calls whose config was not planned (for tests: a plan that drifted from the
            study runs correctly, only slower).
        taken: planned configs that no worker had started, run here instead.
    """

    def __init__(
        self,
        configs: Iterable[RunConfig],
        *,
        first: Iterable[RunConfig] = (),
        workers: int | None = None,
    ) -> None:
        planned = list(dict.fromkeys(configs))
        n = min(default_workers() if workers is None else workers, len(planned)) - 1
        self._futures: dict[RunConfig, concurrent.futures.Future[_Parts]] = {}
        self._done: dict[RunConfig, RunResult] = {}
        self._pool: concurrent.futures.ProcessPoolExecutor | None = None
        self.misses = 0
        self.taken = 0
        if n < 1:
            return
        self._pool = process_pool(n)
        early = [c for c in dict.fromkeys(first) if c in planned]
        rest = sorted((c for c in planned if c not in early), key=_steps, reverse=True)
        for config in early + rest:
            self._futures[config] = self._pool.submit(_run, config)

    def __call__(self, config: RunConfig) -> RunResult:
        """The run of ``config``, as :func:`~twolink_mj.runs.config.execute` returns it.

        A config asked for again gets the same result, not a second run (a run is
        deterministic).
        """
        if config in self._done:
            return self._done[config]
        future = self._futures.pop(config, None)
        if future is None or future.cancel():  # not planned, or not started: run it now
            if future is None:
                self.misses += 1
            else:
                self.taken += 1
            result = execute(config)
        else:
            while not future.done() and self._take_last():
                pass  # a worker has it: meanwhile this process runs what none has started
            try:
                traj, metrics, q_linear, qdot_linear = future.result()
            except Exception:  # BrokenProcessPool included
                # The worker's error (a divergence, say) is raised again here, as a run in
                # this process raises it, with its traceback and partial trajectory intact.
                result = execute(config)
            else:
                result = RunResult(config, config.load(), traj, metrics, q_linear, qdot_linear)
        self._done[config] = result
        return result

    def _take_last(self) -> bool:
        """Run here the last planned config that no worker has started; False if none is left.

        The last, the shortest: the workers go on from the longest, so the two ends meet. A
        run that fails here is left to fail again where it is asked for, as its own error.
        """
        for config, future in reversed(self._futures.items()):
            if future.cancelled() or not future.cancel():
                continue
            self.taken += 1
            try:
                result = execute(config)
            except Interrupted:
                raise
            except Exception:
                return True
            del self._futures[config]
            self._done[config] = result
            return True
        return False

    def close(self, *, finished: bool = True) -> None:
        """Stop the workers; unless ``finished``, end those still running at once."""
        pool, self._pool = self._pool, None
        self._futures.clear()
        self._done.clear()
        if pool is not None:
            shut_down(pool, finished=finished)

    def __enter__(self) -> RunsAhead:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close(finished=exc_type is None)

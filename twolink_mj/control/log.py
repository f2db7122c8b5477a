"""What a controller records about itself, once per control instant.

Every controller of the comparison keeps a :class:`ControlLog`, one entry per ``control()``
call (compute time, status, fallback, at-limit flags, iterations); :meth:`ControlLog.freeze`
gives the frozen :class:`ControlRecord` that the comparison reads. The statuses are listed in
``docs/controllers.md`` ("The control log").
"""

from __future__ import annotations

import dataclasses
import time
from collections import Counter
from typing import Any

import numpy as np
from numpy.typing import NDArray

OK_STATUSES = ("law", "inactive", "solved")


@dataclasses.dataclass(frozen=True)
class ControlRecord:
    """A controller's per-call record of one run; every array has one entry per call.

    Attributes:
        compute_s: wall time of each ``control()`` call [s], (n,).
        status: what produced each call's torque (see the module docstring), (n,).
        fallback: True where the controller's fallback produced the torque, (n,).
        at_limit: True where the commanded |τi| is at its limit, (n, 2).
        iterations: solver iterations of each call (0 without a solver), (n,).
        excess: how far the solver's torque went past the box before the final clip [N m], (n,).
    """

    compute_s: NDArray[np.float64]
    status: tuple[str, ...]
    fallback: NDArray[np.bool_]
    at_limit: NDArray[np.bool_]
    iterations: NDArray[np.int64]
    excess: NDArray[np.float64]

    @property
    def n(self) -> int:
        """Number of control calls."""
        return int(self.compute_s.shape[0])

    def status_counts(self) -> dict[str, int]:
        """How many calls ended with each status."""
        return dict(Counter(self.status))

    def failures(self) -> int:
        """Calls whose status is not one of ``OK_STATUSES``."""
        return sum(1 for s in self.status if s not in OK_STATUSES)


class ControlLog:
    """Per-call lists that ``control()`` appends to; cheap enough for the hot loop."""

    def __init__(self) -> None:
        self.compute_s: list[float] = []
        self.status: list[str] = []
        self.fallback: list[bool] = []
        self.at_limit: list[tuple[bool, bool]] = []
        self.iterations: list[int] = []
        self.excess: list[float] = []

    def clear(self) -> None:
        """Forget everything (before a new run with the same controller)."""
        for values in vars(self).values():
            values.clear()

    def append(
        self,
        compute_s: float,
        status: str,
        at_limit: tuple[bool, bool],
        *,
        fallback: bool = False,
        iterations: int = 0,
        excess: float = 0.0,
    ) -> None:
        """Record one call."""
        self.compute_s.append(compute_s)
        self.status.append(status)
        self.fallback.append(fallback)
        self.at_limit.append(at_limit)
        self.iterations.append(iterations)
        self.excess.append(excess)

    def freeze(self) -> ControlRecord:
        """The frozen record of what was logged so far."""
        n = len(self.compute_s)
        return ControlRecord(
            compute_s=np.asarray(self.compute_s, dtype=float),
            status=tuple(self.status),
            fallback=np.asarray(self.fallback, dtype=bool),
            at_limit=np.asarray(self.at_limit, dtype=bool).reshape(n, 2),
            iterations=np.asarray(self.iterations, dtype=np.int64),
            excess=np.asarray(self.excess, dtype=float),
        )


class Timed:
    """A controller without a log of its own, timed per call so that a comparison can read it.

    Every call is logged with the status ``"law"`` and at-limit flags from ``tau_max``; the
    torques pass through untouched.

    Args:
        inner: the controller (the :class:`~twolink_mj.control.protocol.Controller` protocol).
        tau_max: the torque box [N m] of the run, (2,), or None.
    """

    def __init__(self, inner: Any, tau_max: tuple[float, float] | None) -> None:
        self.inner = inner
        self.tau_max = tau_max
        self.log = ControlLog()

    def reset(self, t0: float, q: tuple[float, float], qdot: tuple[float, float]) -> None:
        """Forget the log, reset the controller."""
        self.log.clear()
        self.inner.reset(t0, q, qdot)

    def control(self, t: float, q1: float, q2: float, w1: float, w2: float) -> Any:
        """The controller's output, its compute time logged."""
        start = time.perf_counter()
        out = self.inner.control(t, q1, q2, w1, w2)
        elapsed = time.perf_counter() - start
        lim = self.tau_max
        at = (False, False) if lim is None else (abs(out[0]) >= lim[0], abs(out[1]) >= lim[1])
        self.log.append(elapsed, "law", at)
        return out

    def control_record(self) -> ControlRecord:
        """The log of the calls since the last ``reset``."""
        return self.log.freeze()

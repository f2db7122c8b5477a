"""The controller protocol: what the closed loop asks of every controller, ours or a user's.

A controller has ``reset(t0, q, qdot)`` and ``control(t, q1, q2, w1, w2)``, which returns
``(τ1, τ2)`` or ``(τ1, τ2, v1, v2)`` on plain floats; optionally a per-call log
(:class:`Logged`); and, for the batch engine, ``reset_batch`` / ``control_batch`` on (N, 2)
arrays (:class:`BatchController`), row i bit for bit what ``control`` returns on arm i. The
full contract is in ``docs/controllers.md`` ("The controller protocol").
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from twolink_mj.control.log import ControlRecord
from twolink_mj.errors import ConfigError

ControlOutput = tuple[float, float] | tuple[float, float, float, float]
TorqueFn = Callable[[float, float, float, float, float, float], tuple[float, float]]


@runtime_checkable
class Controller(Protocol):
    """What the closed loop (:func:`twolink_mj.sim.closed_loop.simulate`) calls."""

    def reset(self, t0: float, q: tuple[float, float], qdot: tuple[float, float]) -> None:
        """Start a run at time t0 [s] from angles q [rad] and rates qdot [rad/s]."""
        ...

    def control(self, t: float, q1: float, q2: float, w1: float, w2: float) -> ControlOutput:
        """Torques (τ1, τ2) [N m], optionally followed by (v1, v2) [rad/s^2]."""
        ...


def check_controller(controller: object) -> None:
    """Refuse an object that lacks ``reset`` or ``control``, before a run starts.

    Raises:
        ConfigError: naming the class, the missing method and what a controller needs.
    """
    missing = [m for m in ("reset", "control") if not callable(getattr(controller, m, None))]
    if missing:
        raise ConfigError(
            f"controller {type(controller).__name__} has no {' and no '.join(missing)} method; "
            "a controller needs reset(t0, q, qdot) and control(t, q1, q2, w1, w2) -> "
            "(tau1, tau2) (see twolink_mj.control.protocol.Controller)"
        )


@runtime_checkable
class Logged(Protocol):
    """A controller that logs each call (compute time, solver status, at-limit flags)."""

    def control_record(self) -> ControlRecord:
        """The log of the calls since the last ``reset``."""
        ...


@runtime_checkable
class BatchController(Protocol):
    """What the batch engine (:func:`twolink_mj.sim.batch.simulate_batch`) calls, on N arms."""

    def reset_batch(self, t0: float, q: NDArray[np.float64], qdot: NDArray[np.float64]) -> None:
        """Start N runs at time t0 [s] from angles q [rad] and rates qdot [rad/s], (N, 2)."""
        ...

    def control_batch(
        self, t: float, q: NDArray[np.float64], qdot: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Torques [N m], (N, 2), or torques and v [rad/s^2], (N, 4), at (N, 2) states."""
        ...

"""The controller protocol: what the closed loop asks of every controller, ours or a user's.

A controller is any object with two methods::

    reset(t0, q, qdot)                 # once, before the first control call of a run
    control(t, q1, q2, w1, w2)         # once per control instant (w = q̇)

``control`` gets the time t [s] and the *measured* state on plain floats (angles [rad], rates
[rad/s]) and returns the torques to command, ``(τ1, τ2)`` [N m], or ``(τ1, τ2, v1, v2)`` when
the controller also has a synthetic acceleration v [rad/s^2] to report (the feedback-linearized
laws do). A run's controller returns the same length at every call. Floats in, a tuple out:
a numpy round-trip per call would cost as much as the physics step itself.

Optionally a controller keeps a per-call log (:class:`Logged`): ``control_record()`` returns
the :class:`~twolink_mj.control.log.ControlRecord` of compute time, status and at-limit flags
that the comparison reads after each run.

The controller never sees the plant: it carries its own (nominal) model, built by whoever
builds the controller.

The batch protocol (:class:`BatchController`), for the batch engine
(:func:`twolink_mj.sim.batch.simulate_batch`): the same controller on N arms at once, on
(N, 2) arrays::

    reset_batch(t0, q, qdot)           # once, before the first control call; q, qdot (N, 2)
    control_batch(t, q, qdot) -> out   # (N, 2) torques [N m], or (N, 4) with v [rad/s^2]

Row i of ``out`` must be, bit for bit, what ``control`` returns on arm i's floats (the engine's
runs then equal the scalar loop's). Distinct controller objects, one per arm, may share one
batch if their class has ``stack(controllers) -> BatchController | None`` (the closed-form
laws: :mod:`~twolink_mj.control.vector_law`); without it each object runs its own arms.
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

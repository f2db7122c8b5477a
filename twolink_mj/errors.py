"""The package's one exception family.

Every error a user can cause derives from :class:`TwolinkError`, so the command line can turn it
into a one-line message and a non-zero exit code without hiding programming errors.
"""

from __future__ import annotations

from typing import Any


class TwolinkError(Exception):
    """Base class of every error raised on bad input or a failed run."""


class ModelError(TwolinkError):
    """The MJCF is missing, malformed, or not the planar two-hinge arm the controller assumes."""


class ConfigError(TwolinkError, ValueError):
    """A parameter is out of its valid range (the message names the value and the valid range).

    Attributes:
        param: the Python parameter the message names first (``"move_time"``), or None. The
            library speaks of parameters; the command line maps ``param`` to its own flag
            (``--move-time``) in one place.
    """

    def __init__(self, message: str, *, param: str | None = None) -> None:
        super().__init__(message)
        self.param = param


class SimulationDiverged(TwolinkError):
    """MuJoCo flagged the state as unstable; ``trajectory`` holds every step recorded before it.

    Attributes:
        trajectory: the partial :class:`~twolink_mj.sim.closed_loop.Trajectory` up to the last good
            step.
    """

    def __init__(self, message: str, trajectory: Any) -> None:
        super().__init__(message)
        self.trajectory = trajectory


class Interrupted(TwolinkError):
    """The run was stopped by the user (SIGINT); ``trajectory`` holds what was computed."""

    def __init__(self, message: str, trajectory: Any) -> None:
        super().__init__(message)
        self.trajectory = trajectory


class WriteFailed(TwolinkError):
    """A file of the run could not be written (a full disk, an I/O error); exit code 1.

    Attributes:
        reason: one line, e.g. ``"No space left on device (writing run.rrd)"``; the manifest's
            status is ``failed: <reason>`` where it still fits.
        note: what the output folder holds now (set by the code that staged the run).
    """

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason
        self.note = ""

    def __str__(self) -> str:
        return f"{self.reason}; {self.note}" if self.note else self.reason

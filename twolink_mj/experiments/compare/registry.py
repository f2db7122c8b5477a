"""The comparison's controllers: the catalogue's, :mod:`twolink_mj.experiments.catalog.controllers`.

Kept under this path for the callers that import it from here.
"""

from twolink_mj.experiments.catalog.controllers import (
    CONTROLLERS,
    DEFAULT_DURATION,
    DEFAULT_LIMITS,
    DEFAULT_MPC,
    CompareSettings,
    ControllerEntry,
)

__all__ = [
    "CONTROLLERS",
    "DEFAULT_DURATION",
    "DEFAULT_LIMITS",
    "DEFAULT_MPC",
    "CompareSettings",
    "ControllerEntry",
]

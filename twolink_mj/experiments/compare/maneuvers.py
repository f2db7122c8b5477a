"""The comparison's tasks: the catalogue's (:mod:`twolink_mj.experiments.catalog.maneuvers`).

Kept under this path for the callers that import it from here.
"""

from twolink_mj.experiments.catalog.maneuvers import (
    MANEUVERS,
    TRACKING_TASKS,
    Maneuver,
    maneuvers_from,
)

__all__ = ["MANEUVERS", "TRACKING_TASKS", "Maneuver", "maneuvers_from"]

"""The controller factory: the one signature of every catalogue entry and every user's controller.

``factory(model, target, limits, run, **params) -> Controller``: the nominal
:class:`~twolink_mj.plant.params.ArmParams`, the set point or a moving reference, the torque box
or None, the run's :class:`RunSettings`, and keyword parameters. Each argument is described in
``docs/controllers.md`` ("The controller factory").
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from twolink_mj.control.reference import Reference
from twolink_mj.errors import ConfigError
from twolink_mj.validate import positive

Target = tuple[float, float] | Reference
ControllerFactory = Callable[..., Any]


@dataclasses.dataclass(frozen=True)
class RunSettings:
    """What a factory knows of the run its controller is built for.

    Attributes:
        period: control period [s] (``control_every`` physics steps).
        timestep: physics timestep [s].
    """

    period: float
    timestep: float

    def __post_init__(self) -> None:
        positive("period", self.period)
        positive("timestep", self.timestep)


def set_point(target: Target, who: str) -> tuple[float, float]:
    """``target`` as a set point θd [rad], for a factory without a tracking version.

    Raises:
        ConfigError: ``target`` is a moving reference.
    """
    if isinstance(target, Reference):
        raise ConfigError(f"controller {who!r} has no tracking version (it takes a set point)")
    return (float(target[0]), float(target[1]))

"""The controller factory: the one signature that builds every controller, ours or a user's.

A factory is any callable::

    factory(model, target, limits, run, **params) -> Controller

* ``model``: the controller's nominal :class:`~twolink_mj.plant.params.ArmParams` (never the
  perturbed plant);
* ``target``: the set point θd [rad] as a tuple ``(θd1, θd2)``, or a moving
  :class:`~twolink_mj.control.reference.Reference` on a tracking task;
* ``limits``: the :class:`~twolink_mj.plant.torque_box.TorqueLimits` box of the plant, or None;
* ``run``: the run's :class:`RunSettings` (control period and physics timestep [s]);
* ``params``: keyword parameters, from a config file's ``[controllers.NAME]`` table or the
  comparison's shared tuning.

It returns an object of the :class:`~twolink_mj.control.protocol.Controller` protocol. A
factory that cannot follow a moving reference raises
:class:`~twolink_mj.errors.ConfigError` when given one.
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

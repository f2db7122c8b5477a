"""The plant's torque box |τi| <= τmax,i, set in the MJCF's own actuator limits.

:func:`box_spec` edits the plant's :class:`mujoco.MjSpec` (``ctrlrange`` and ``forcerange``
of both motors; :func:`~twolink_mj.plant.builder.build_plant` takes ``limits=``), so no second
copy of the plant's constants exists; MuJoCo then clamps every control to the box, whatever a
controller commands. Controllers read the same
:class:`TorqueLimits` to respect the box themselves (:mod:`twolink_mj.control.saturation`).
"""

from __future__ import annotations

import dataclasses
from typing import TypeAlias

import mujoco

from twolink_mj.errors import ConfigError
from twolink_mj.validate import pair, positive


@dataclasses.dataclass(frozen=True)
class TorqueLimits:
    """A symmetric torque box |τi| <= tau_max[i].

    Attributes:
        tau_max: limit of joint 1 and of joint 2 [N m], each > 0.
    """

    tau_max: tuple[float, float]

    def __post_init__(self) -> None:
        t1, t2 = pair("tau_max", self.tau_max)
        object.__setattr__(
            self, "tau_max", (positive("tau_max[0]", t1), positive("tau_max[1]", t2))
        )

    @classmethod
    def of(cls, tau_max: TauMax) -> TorqueLimits | None:
        """Normalize a limit given as None (no limit), one value, a pair or a TorqueLimits."""
        if tau_max is None or isinstance(tau_max, TorqueLimits):
            return tau_max
        return cls(pair("tau_max", tau_max))

    def excess(self, tau1: float, tau2: float) -> float:
        """How far (τ1, τ2) [N m] lies outside the box, in the worse joint [N m]; 0 inside."""
        t1, t2 = self.tau_max
        return max(abs(tau1) - t1, abs(tau2) - t2, 0.0)

    def label(self) -> str:
        """Short text for tables: ``"100"`` or ``"100/50"`` [N m]."""
        t1, t2 = self.tau_max
        return f"{t1:g}" if t1 == t2 else f"{t1:g}/{t2:g}"


TauMax: TypeAlias = float | tuple[float, float] | TorqueLimits | None
"""A torque box as a controller takes it: None (no box), one limit, a pair [N m], or the box."""


def limit_label(limits: TorqueLimits | None) -> str:
    """``"none"`` for no limit, else :meth:`TorqueLimits.label`."""
    return "none" if limits is None else limits.label()


def box_spec(spec: mujoco.MjSpec, limits: TorqueLimits | None) -> mujoco.MjSpec:
    """A copy of ``spec`` whose two motors clamp ctrl to ±tau_max/gear and force to ±tau_max.

    Raises:
        ConfigError: if the spec does not have the arm's two actuators with gear > 0.
    """
    spec = spec.copy()
    if limits is None:
        return spec
    if len(spec.actuators) != 2:
        raise ConfigError(f"torque limits need the arm's 2 actuators; found {len(spec.actuators)}")
    for act, t in zip(spec.actuators, limits.tau_max, strict=True):
        gear = float(act.gear[0])
        if gear <= 0:
            raise ConfigError(
                f"actuator {act.name!r} has gear {gear:g}; torque limits need gear > 0"
            )
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-t / gear, t / gear]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-t, t]
    return spec

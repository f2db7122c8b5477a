"""The controller's nominal model of the arm, read from a compiled plant.

:class:`ArmParams` is what the analytic dynamics and every controller use. It is the model the
controller *believes*; the plant (the MJCF as MuJoCo compiles it) may differ, and
:func:`unmodeled` lists what the point-mass model leaves out of a given plant.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from twolink_mj.errors import ModelError
from twolink_mj.plant.mjcf import arm_bodies, check_arm
from twolink_mj.validate import positive


@dataclasses.dataclass(frozen=True)
class ArmParams:
    """Nominal parameters of the paper's arm (eq. 6).

    Attributes:
        m1: point mass at the elbow [kg].
        m2: point mass at the tip [kg].
        l1: length of link 1, shoulder to elbow [m].
        l2: length of link 2, elbow to tip [m].
        g: gravitational acceleration, pointing down [m/s^2].
    """

    m1: float
    m2: float
    l1: float
    l2: float
    g: float

    def __post_init__(self) -> None:
        for name in ("m1", "m2", "l1", "l2"):
            positive(f"ArmParams.{name}", getattr(self, name))
        if not np.isfinite(self.g) or self.g < 0:
            raise ModelError(f"ArmParams.g = {self.g} must be finite and >= 0")

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> ArmParams:
        """Read the parameters from a compiled model, after checking it is the paper's arm.

        Raises:
            ModelError: if the model is not a planar chain of two parallel hinges, each driven
                by one actuator, with point masses on the link axes, and gravity along -z.
        """
        check_arm(model)
        b1, b2 = arm_bodies(model)
        l1 = float(np.linalg.norm(model.body_pos[b2]))
        l2 = float(np.linalg.norm(model.body_ipos[b2]))
        g = float(-model.opt.gravity[2])
        return cls(m1=float(model.body_mass[b1]), m2=float(model.body_mass[b2]), l1=l1, l2=l2, g=g)


def unmodeled(model: mujoco.MjModel) -> dict[str, list[float]]:
    """What the point-mass model of :class:`ArmParams` leaves out of this plant.

    Returns:
        Only the nonzero terms, by name: ``damping`` [N m s/rad], ``frictionloss`` [N m] and
        ``armature`` [kg m^2] per joint, ``actuator_gain`` (relative error of each motor's
        gear, gear - 1), and ``rotational_inertia`` [kg m^2] of each link beyond a point mass
        (the largest principal inertia, where above 1e-9). Empty for the paper's arm.
    """
    b1, b2 = arm_bodies(model)
    found: dict[str, list[float]] = {}
    for key, values in (
        ("damping", model.dof_damping),
        ("frictionloss", model.dof_frictionloss),
        ("armature", model.dof_armature),
        ("actuator_gain", model.actuator_gear[:, 0] - 1.0),
        ("rotational_inertia", model.body_inertia[[b1, b2]].max(axis=1)),
    ):
        row = [float(x) for x in values]
        tol = 1e-9 if key == "rotational_inertia" else 0.0
        if any(abs(x) > tol for x in row):
            found[key] = row
    return found

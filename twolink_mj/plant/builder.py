"""The plant of a run and the nominal model its controller believes, from one MJCF.

:func:`build_plant` compiles the MjModel that a run steps: the file's spec, the torque box in its
actuators (:func:`~twolink_mj.plant.torque_box.box_spec`), the perturbations
(:class:`~twolink_mj.plant.perturbation.PlantPerturbation`), then the run's option overrides.
:func:`nominal_params` reads the same file without the perturbations: what the controller
believes.
"""

from __future__ import annotations

from pathlib import Path

import mujoco

from twolink_mj.plant.mjcf import compile_plant, plant_spec
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.perturbation import PlantPerturbation
from twolink_mj.plant.torque_box import TorqueLimits, box_spec


def build_plant(
    path: str | Path | None = None,
    *,
    perturbation: PlantPerturbation | None = None,
    limits: TorqueLimits | None = None,
    gravity: float | None = None,
    timestep: float | None = None,
    integrator: str | None = None,
    spec: mujoco.MjSpec | None = None,
) -> mujoco.MjModel:
    """The plant: the MJCF with the torque box and the perturbations, compiled and checked.

    Args:
        path: MJCF file; defaults to ``models/twolink.xml``.
        perturbation: edits of the plant; None or empty for the file as it is.
        limits: the torque box of the motors, or None.
        gravity: the nominal g [m/s^2] of this run (shared with the controller); a
            ``gravity`` perturbation overrides it for the plant alone.
        timestep: physics timestep [s]; None keeps the file's.
        integrator: one of ``twolink_mj.plant.mjcf.INTEGRATORS``; None keeps the file's.
        spec: the parsed MJCF, to skip reading ``path`` again (it is copied, not edited).

    Raises:
        ModelError: the file is missing, malformed or not the arm.
        ConfigError: a value is out of range.
    """
    base = spec if spec is not None else plant_spec(path)
    edited = box_spec(base, limits)
    if perturbation:
        edited = perturbation.apply(edited)
        if perturbation.get("gravity") is not None:
            gravity = perturbation.get("gravity")
    return compile_plant(edited, gravity=gravity, timestep=timestep, integrator=integrator)


def nominal_params(
    path: str | Path | None = None,
    *,
    gravity: float | None = None,
    spec: mujoco.MjSpec | None = None,
) -> ArmParams:
    """The controller's model: the MJCF's M1, M2, L1, L2 and g (or the run's nominal g)."""
    base = spec if spec is not None else plant_spec(path)
    return ArmParams.from_model(compile_plant(base, gravity=gravity))

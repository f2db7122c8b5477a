"""The options of a run's plant beyond its edits: which MJCF, and its g, timestep, integrator.

:class:`PlantOptions` is built once where the options enter (the command line's
``--model/--gravity/--timestep/--integrator``, a run's config, a sweep's settings) and builds
every plant and nominal model of the run through the cached
:func:`~twolink_mj.plant.builder.build_plant`.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco

from twolink_mj.plant.builder import build_plant, nominal_params
from twolink_mj.plant.mjcf import INTEGRATORS
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.perturbation import PlantPerturbation
from twolink_mj.plant.torque_box import TorqueLimits
from twolink_mj.validate import non_negative, one_of, positive


@dataclasses.dataclass(frozen=True)
class PlantOptions:
    """The MJCF and the option overrides of a run's plant, each checked.

    ``control_every`` is not one of them: it is the controller's period in physics steps,
    a setting of the closed loop (and of each controller: the NMPC keeps its own period),
    not of the MjModel, which is the same whatever the period.

    Attributes:
        model_path: MJCF file, or None for ``models/twolink.xml``.
        gravity: g [m/s^2], pointing down, of the plant and the controller's model; None keeps
            the MJCF's.
        timestep: physics timestep [s]; None keeps the MJCF's.
        integrator: one of ``twolink_mj.plant.mjcf.INTEGRATORS``; None keeps the MJCF's.
    """

    model_path: str | None = None
    gravity: float | None = None
    timestep: float | None = None
    integrator: str | None = None

    def __post_init__(self) -> None:
        if isinstance(self.model_path, Path):
            object.__setattr__(self, "model_path", str(self.model_path))
        if self.gravity is not None:
            non_negative("gravity", self.gravity)
        if self.timestep is not None:
            positive("timestep", self.timestep)
        if self.integrator is not None:
            one_of("integrator", self.integrator, sorted(INTEGRATORS))

    @classmethod
    def of_model(cls, model: mujoco.MjModel, model_path: str | None = None) -> PlantOptions:
        """The options ``model`` was compiled with (its g, timestep and integrator)."""
        kind = int(model.opt.integrator)
        return cls(
            model_path=model_path,
            gravity=float(-model.opt.gravity[2]),
            timestep=float(model.opt.timestep),
            integrator=next(k for k, v in INTEGRATORS.items() if int(v) == kind),
        )

    def build(
        self,
        *,
        perturbation: PlantPerturbation | None = None,
        limits: TorqueLimits | None = None,
    ) -> mujoco.MjModel:
        """The plant with these options, its edits and its torque box (cached, shared)."""
        return build_plant(
            self.model_path,
            perturbation=perturbation,
            limits=limits,
            gravity=self.gravity,
            timestep=self.timestep,
            integrator=self.integrator,
        )

    def nominal(self) -> ArmParams:
        """The controller's model: the unedited MJCF under this nominal g."""
        return nominal_params(self.model_path, gravity=self.gravity)

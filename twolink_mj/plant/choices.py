"""The plant's named options, as plain text: Coriolis variants, integrators, elbow branches.

They live apart from the modules that use them (:mod:`.dynamics`, :mod:`.mjcf`,
:mod:`.kinematics`) because those import numpy and MuJoCo, and the command line's ``--help``
lists these names without either: this module imports nothing.
"""

from __future__ import annotations

from typing import Literal

CoriolisVariant = Literal["lagrangian", "printed"]
CORIOLIS_VARIANTS: tuple[str, ...] = ("lagrangian", "printed")
# MuJoCo's integrators by the name the MJCF gives them (mjINT_<NAME> in mujoco.mjtIntegrator).
INTEGRATOR_NAMES: tuple[str, ...] = ("euler", "rk4", "implicit", "implicitfast")
Elbow = Literal["positive", "negative"]
ELBOWS: tuple[str, ...] = ("positive", "negative")

"""The plant of a run and the nominal model its controller believes, from one MJCF, cached.

:func:`build_plant` builds the MjModel a run steps: the file's spec, the torque box in its
actuators (:func:`~twolink_mj.plant.torque_box.box_spec`), the perturbations
(:class:`~twolink_mj.plant.perturbation.PlantPerturbation`), then the run's option overrides.
:func:`nominal_params` reads the same file without the perturbations: what the controller
believes. Simulate, compare and sweep build their plants here (through
:class:`~twolink_mj.plant.options.PlantOptions`); :func:`~twolink_mj.plant.mjcf.load_model`
remains the plain, uncached compile of a file.

Both are cached per file version: the key holds the file's absolute path, its ``st_mtime_ns``
and its size, so an edited MJCF is read again in the same process, and an unchanged one is
parsed and compiled once per set of edits (about 0.7 ms a compile, a few % of a short run,
and every sample of a sweep and every run of a comparison asks again).
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

import mujoco

from twolink_mj.plant.mjcf import DEFAULT_MODEL_PATH, compile_plant, plant_spec
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.perturbation import PlantPerturbation
from twolink_mj.plant.torque_box import TorqueLimits, box_spec

Stamp = tuple[int, int] | None
"""A file's version: (``st_mtime_ns``, ``st_size``), or None when it cannot be read."""


def file_version(path: str | Path | None) -> tuple[str, Stamp]:
    """The MJCF's absolute path (None: ``models/twolink.xml``) and its version stamp."""
    where = os.path.abspath(DEFAULT_MODEL_PATH if path is None else path)
    try:
        st = os.stat(where)
    except OSError:
        return where, None  # plant_spec says what is wrong with it
    return where, (st.st_mtime_ns, st.st_size)


def model_spec(path: str | Path | None = None) -> mujoco.MjSpec:
    """The MJCF's spec as this version of the file holds it, parsed once per version.

    The spec is shared: copy it before editing (``box_spec`` and the perturbations do).

    Raises:
        ModelError: the file is missing or malformed.
    """
    where, stamp = file_version(path)
    if stamp is None:
        return plant_spec(where)
    return _spec(where, stamp)


@lru_cache(maxsize=8)
def _spec(where: str, stamp: Stamp) -> mujoco.MjSpec:
    del stamp  # part of the key only
    return plant_spec(where)


def build_plant(
    path: str | Path | None = None,
    *,
    perturbation: PlantPerturbation | None = None,
    limits: TorqueLimits | None = None,
    gravity: float | None = None,
    timestep: float | None = None,
    integrator: str | None = None,
) -> mujoco.MjModel:
    """The plant: the MJCF with the torque box and the perturbations, compiled and checked.

    The model is cached (see the module docstring) and shared by every caller that asks for
    the same plant: nothing that runs on it edits it (each run has its own ``MjData``); edit a
    copy (``copy.copy(model)``) instead.

    Args:
        path: MJCF file; defaults to ``models/twolink.xml``.
        perturbation: edits of the plant; None or empty for the file as it is.
        limits: the torque box of the motors, or None.
        gravity: the nominal g [m/s^2] of this run (shared with the controller); a
            ``gravity`` perturbation overrides it for the plant alone.
        timestep: physics timestep [s]; None keeps the file's.
        integrator: one of ``twolink_mj.plant.mjcf.INTEGRATORS``; None keeps the file's.

    Raises:
        ModelError: the file is missing, malformed or not the arm.
        ConfigError: a value is out of range.
    """
    where, stamp = file_version(path)
    edits: _Edits = (perturbation or PlantPerturbation(), limits, gravity, timestep, integrator)
    if stamp is None:
        return _build(where, edits)
    # The key holds the values' repr too, which tells -0.0 from 0.0 (equal, with equal hashes).
    return _compiled(repr(edits), where, stamp, edits)


_Edits = tuple[PlantPerturbation, TorqueLimits | None, float | None, float | None, str | None]
"""A plant's edits: perturbation, torque box, gravity, timestep, integrator."""


@lru_cache(maxsize=512)
def _compiled(exact: str, where: str, stamp: Stamp, edits: _Edits) -> mujoco.MjModel:
    del exact, stamp  # parts of the key only
    return _build(where, edits)


def _build(where: str, edits: _Edits) -> mujoco.MjModel:
    perturbation, limits, gravity, timestep, integrator = edits
    edited = box_spec(model_spec(where), limits)
    if perturbation:
        edited = perturbation.apply(edited)
        if perturbation.get("gravity") is not None:
            gravity = perturbation.get("gravity")
    return compile_plant(edited, gravity=gravity, timestep=timestep, integrator=integrator)


def nominal_params(path: str | Path | None = None, *, gravity: float | None = None) -> ArmParams:
    """The controller's model: the MJCF's M1, M2, L1, L2 and g (or the run's nominal g).

    Cached per file version and g, as :func:`build_plant` is.
    """
    return ArmParams.from_model(build_plant(path, gravity=gravity))

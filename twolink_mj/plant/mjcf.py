"""Loading the arm's MJCF as the plant, and checking that it is the two-link arm.

The MJCF in ``models/`` is the one source of the plant's physical parameters: nothing here
repeats M1, M2, L1, L2 or g as constants. Every plant goes through :class:`mujoco.MjSpec`
(:func:`plant_spec`, :func:`compile_plant`), which adds a block of sensors (q, q̇, actuator
force, and ``framepos`` of the elbow and the tip), so that the closed loop records what the
plant did, as MuJoCo measured it.
"""

from __future__ import annotations

import sys
from pathlib import Path

import mujoco
import numpy as np

from twolink_mj.errors import ConfigError, ModelError
from twolink_mj.plant.choices import INTEGRATOR_NAMES
from twolink_mj.validate import positive


def _default_model_path() -> Path:
    """``models/twolink.xml`` of the checkout, or the copy a wheel installs under share/."""
    checkout = Path(__file__).resolve().parents[2] / "models" / "twolink.xml"
    installed = Path(sys.prefix) / "share" / "twolink_mj" / "models" / "twolink.xml"
    return checkout if checkout.is_file() or not installed.is_file() else installed


DEFAULT_MODEL_PATH = _default_model_path()

INTEGRATORS = {
    name: getattr(mujoco.mjtIntegrator, f"mjINT_{name.upper()}") for name in INTEGRATOR_NAMES
}

_TOL = 1e-9


def _close(a: object, b: object) -> bool:
    """``np.allclose(a, b, atol=1e-9)`` without its overhead (checked once per run)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return bool(np.all(np.abs(a - b) <= _TOL + 1e-5 * np.abs(b)))


def arm_bodies(model: mujoco.MjModel) -> tuple[int, int]:
    """Body ids of link 1 and link 2 (the bodies of the two joints)."""
    b1 = int(model.jnt_bodyid[0])
    b2 = int(model.jnt_bodyid[1])
    return b1, b2


def check_arm(model: mujoco.MjModel) -> None:
    """Refuse a model that is not the planar two-link arm, saying what was found instead.

    Raises:
        ModelError: naming the first property that does not match.
    """
    hinge = mujoco.mjtJoint.mjJNT_HINGE
    if model.njnt != 2 or model.nq != 2 or model.nv != 2:
        raise ModelError(
            f"expected a chain of 2 hinge joints (njnt=nq=nv=2); found njnt={model.njnt}, "
            f"nq={model.nq}, nv={model.nv}"
        )
    kinds = [int(k) for k in model.jnt_type]
    if any(k != hinge for k in kinds):
        names = [mujoco.mjtJoint(k).name for k in kinds]
        raise ModelError(f"both joints must be hinges; found {names}")
    b1, b2 = arm_bodies(model)
    if model.body_parentid[b1] != 0 or model.body_parentid[b2] != b1:
        raise ModelError(
            "joints must form a chain world -> link 1 -> link 2; found joint bodies "
            f"{b1} (parent {model.body_parentid[b1]}) and {b2} (parent {model.body_parentid[b2]})"
        )
    if model.nbody != 3:
        raise ModelError(f"expected world + 2 link bodies; found {model.nbody} bodies")
    axes = model.jnt_axis
    if not (_close(axes[0], [0, 1, 0]) and _close(axes[1], [0, 1, 0])):
        raise ModelError(f"both hinge axes must be +y (planar x-z arm); found {axes.tolist()}")
    for b, label in ((b1, "link 1"), (b2, "link 2")):
        if not _close(model.body_quat[b], [1, 0, 0, 0]):
            raise ModelError(f"{label} body must not be rotated; found quat {model.body_quat[b]}")
        if not _close(model.jnt_pos[int(np.flatnonzero(model.jnt_bodyid == b)[0])], 0):
            raise ModelError(f"{label} joint must sit at its body origin")
    if not _close(model.body_pos[b1], 0):
        raise ModelError(f"the shoulder must be at the origin; found {model.body_pos[b1].tolist()}")
    if not _close(model.body_ipos[b1], model.body_pos[b2]):
        raise ModelError(
            "link 1's point mass must sit at the elbow: body_ipos of link 1 "
            f"{model.body_ipos[b1].tolist()} != elbow position {model.body_pos[b2].tolist()}"
        )
    for b, label in ((b1, "link 1"), (b2, "link 2")):
        p = model.body_ipos[b]
        if abs(p[0]) > _TOL or abs(p[1]) > _TOL or p[2] <= 0:
            raise ModelError(f"{label}'s point mass must lie on +z of its body; found {p.tolist()}")
    if not _close(model.opt.gravity[:2], 0) or model.opt.gravity[2] > 0:
        raise ModelError(f"gravity must point along -z; found {model.opt.gravity.tolist()}")
    if model.nu != 2:
        raise ModelError(f"expected 2 actuators (one per joint); found nu={model.nu}")
    targets = sorted(int(j) for j in model.actuator_trnid[:, 0])
    if targets != [0, 1] or any(t != mujoco.mjtTrn.mjTRN_JOINT for t in model.actuator_trntype):
        raise ModelError(f"each joint must have one joint actuator; found targets {targets}")
    for i in range(2):
        if int(model.actuator_trnid[i, 0]) != i:
            raise ModelError("actuator i must drive joint i (shoulder first, then elbow)")


ELBOW_SENSOR = "twolink_elbow"
TIP_SENSOR = "twolink_tip"
# The readout block, in sensordata order: q (2), q̇ (2), actuator torque on each joint (2),
# elbow (x, y, z),
# tip (x, y, z). One contiguous block, so the loop reads a row with one call.
READOUT_SENSORS = (
    "twolink_q1",
    "twolink_q2",
    "twolink_qdot1",
    "twolink_qdot2",
    "twolink_force1",
    "twolink_force2",
    ELBOW_SENSOR,
    TIP_SENSOR,
)
READOUT_SIZE = 12


def with_readout(spec: mujoco.MjSpec) -> mujoco.MjSpec:
    """``spec`` with the readout block at the end of its sensors (any old copy removed).

    The sensors are MuJoCo's own readings of the plant; ``mj_step`` evaluates them at the
    state the step starts from and the force at the step's first stage. Joints and actuators
    without a name get one, as a sensor must name its object.
    """
    for sensor in [s for s in spec.sensors if s.name in READOUT_SENSORS]:
        spec.delete(sensor)
    bodies = [b for b in spec.bodies if b.name != "world"]
    if len(bodies) < 2 or len(spec.joints) < 2 or len(spec.actuators) < 2:
        return spec  # not the arm; check_arm says why after compiling
    for kind, items in (("joint", spec.joints), ("actuator", spec.actuators)):
        for i, item in enumerate(items[:2]):
            if not item.name:
                item.name = f"twolink_{kind}{i + 1}"
    sens = mujoco.mjtSensor
    readings = [
        (sens.mjSENS_JOINTPOS, mujoco.mjtObj.mjOBJ_JOINT, spec.joints[0].name),
        (sens.mjSENS_JOINTPOS, mujoco.mjtObj.mjOBJ_JOINT, spec.joints[1].name),
        (sens.mjSENS_JOINTVEL, mujoco.mjtObj.mjOBJ_JOINT, spec.joints[0].name),
        (sens.mjSENS_JOINTVEL, mujoco.mjtObj.mjOBJ_JOINT, spec.joints[1].name),
        # The actuators' torque on each joint (qfrc_actuator): the gear included, so a gain
        # error shows in what the joint really got.
        (sens.mjSENS_JOINTACTFRC, mujoco.mjtObj.mjOBJ_JOINT, spec.joints[0].name),
        (sens.mjSENS_JOINTACTFRC, mujoco.mjtObj.mjOBJ_JOINT, spec.joints[1].name),
        # framepos of the second body's frame (xpos, the elbow) and of its inertial frame
        # (xipos, the point mass at the tip).
        (sens.mjSENS_FRAMEPOS, mujoco.mjtObj.mjOBJ_XBODY, bodies[1].name),
        (sens.mjSENS_FRAMEPOS, mujoco.mjtObj.mjOBJ_BODY, bodies[1].name),
    ]
    for name, (kind, objtype, objname) in zip(READOUT_SENSORS, readings, strict=True):
        spec.add_sensor(name=name, type=kind, objtype=objtype, objname=objname)
    return spec


def plant_spec(path: str | Path | None = None) -> mujoco.MjSpec:
    """The MJCF as an editable :class:`mujoco.MjSpec` (the start of every plant).

    Raises:
        ModelError: if the file is missing or malformed.
    """
    path = Path(path) if path is not None else DEFAULT_MODEL_PATH
    if not path.is_file():
        raise ModelError(f"MJCF file not found: {path}")
    try:
        return mujoco.MjSpec.from_file(str(path))
    except ValueError as exc:  # MuJoCo raises ValueError on parse errors
        raise ModelError(f"could not load MJCF {path}: {exc}") from exc


def compile_plant(
    spec: mujoco.MjSpec,
    *,
    gravity: float | None = None,
    timestep: float | None = None,
    integrator: str | None = None,
) -> mujoco.MjModel:
    """Compile a plant spec, with the elbow and tip sensors, options overridden, checked.

    Args:
        spec: the plant, from :func:`plant_spec` and any edits; not modified.
        gravity: magnitude of g [m/s^2], pointing down; None keeps the spec's value.
        timestep: physics timestep [s]; None keeps the spec's value.
        integrator: one of ``INTEGRATORS``; None keeps the spec's value.

    Raises:
        ModelError: if the spec does not compile or is not the two-link arm.
        ConfigError: if an override is out of range.
    """
    spec = with_readout(spec.copy())
    try:
        model = spec.compile()
    except ValueError as exc:
        raise ModelError(f"could not compile the plant: {exc}") from exc
    if gravity is not None:
        g = float(gravity)
        if not np.isfinite(g) or g < 0:
            raise ConfigError(f"gravity = {gravity} must be finite and >= 0 [m/s^2]")
        model.opt.gravity[:] = (0.0, 0.0, -g)
    if timestep is not None:
        model.opt.timestep = positive("timestep", timestep)
    if integrator is not None:
        if integrator not in INTEGRATORS:
            raise ConfigError(f"integrator = {integrator!r}; valid: {sorted(INTEGRATORS)}")
        model.opt.integrator = INTEGRATORS[integrator]
    check_arm(model)
    return model


def load_model(
    path: str | Path | None = None,
    *,
    gravity: float | None = None,
    timestep: float | None = None,
    integrator: str | None = None,
) -> mujoco.MjModel:
    """Load and check the arm's MJCF as the plant, optionally overriding options for one run.

    Args:
        path: MJCF file; defaults to ``models/twolink.xml``.
        gravity: magnitude of g [m/s^2], pointing down; None keeps the file's value.
        timestep: physics timestep [s]; None keeps the file's value.
        integrator: one of ``INTEGRATORS``; None keeps the file's value.

    Raises:
        ModelError: if the file is missing, malformed or not the two-link arm.
        ConfigError: if an override is out of range.
    """
    return compile_plant(
        plant_spec(path), gravity=gravity, timestep=timestep, integrator=integrator
    )


def readout_sensors(model: mujoco.MjModel) -> int | None:
    """Address in ``sensordata`` of the readout block (``READOUT_SIZE`` values), or None.

    The block is what :func:`compile_plant` adds: q, q̇, actuator force, elbow, tip. None for a
    model compiled without it (or with it out of order).
    """
    try:
        adrs = [int(model.sensor(name).adr[0]) for name in READOUT_SENSORS]
    except KeyError:
        return None
    expected = [adrs[0] + i for i in range(6)] + [adrs[0] + 6, adrs[0] + 9]
    return adrs[0] if adrs == expected else None

"""Loading the arm's MJCF and reading the controller's nominal parameters from it.

The MJCF in ``models/`` is the one source of the plant's physical parameters: nothing here
repeats M1, M2, L1, L2 or g as constants.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import mujoco
import numpy as np

from twolink_mj.errors import ConfigError, ModelError
from twolink_mj.validate import positive


def _default_model_path() -> Path:
    """``models/twolink.xml`` of the checkout, or the copy a wheel installs under share/."""
    checkout = Path(__file__).resolve().parents[2] / "models" / "twolink.xml"
    installed = Path(sys.prefix) / "share" / "twolink_mj" / "models" / "twolink.xml"
    return checkout if checkout.is_file() or not installed.is_file() else installed


DEFAULT_MODEL_PATH = _default_model_path()

INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}

_TOL = 1e-9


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
        b1, b2 = _arm_bodies(model)
        l1 = float(np.linalg.norm(model.body_pos[b2]))
        l2 = float(np.linalg.norm(model.body_ipos[b2]))
        g = float(-model.opt.gravity[2])
        return cls(m1=float(model.body_mass[b1]), m2=float(model.body_mass[b2]), l1=l1, l2=l2, g=g)


def _arm_bodies(model: mujoco.MjModel) -> tuple[int, int]:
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
    b1, b2 = _arm_bodies(model)
    if model.body_parentid[b1] != 0 or model.body_parentid[b2] != b1:
        raise ModelError(
            "joints must form a chain world -> link 1 -> link 2; found joint bodies "
            f"{b1} (parent {model.body_parentid[b1]}) and {b2} (parent {model.body_parentid[b2]})"
        )
    if model.nbody != 3:
        raise ModelError(f"expected world + 2 link bodies; found {model.nbody} bodies")
    axes = model.jnt_axis
    if not (
        np.allclose(axes[0], [0, 1, 0], atol=_TOL) and np.allclose(axes[1], [0, 1, 0], atol=_TOL)
    ):
        raise ModelError(f"both hinge axes must be +y (planar x-z arm); found {axes.tolist()}")
    for b, label in ((b1, "link 1"), (b2, "link 2")):
        if not np.allclose(model.body_quat[b], [1, 0, 0, 0], atol=_TOL):
            raise ModelError(f"{label} body must not be rotated; found quat {model.body_quat[b]}")
        if not np.allclose(
            model.jnt_pos[int(np.flatnonzero(model.jnt_bodyid == b)[0])], 0, atol=_TOL
        ):
            raise ModelError(f"{label} joint must sit at its body origin")
    if not np.allclose(model.body_pos[b1], 0, atol=_TOL):
        raise ModelError(f"the shoulder must be at the origin; found {model.body_pos[b1].tolist()}")
    if not np.allclose(model.body_ipos[b1], model.body_pos[b2], atol=_TOL):
        raise ModelError(
            "link 1's point mass must sit at the elbow: body_ipos of link 1 "
            f"{model.body_ipos[b1].tolist()} != elbow position {model.body_pos[b2].tolist()}"
        )
    for b, label in ((b1, "link 1"), (b2, "link 2")):
        p = model.body_ipos[b]
        if abs(p[0]) > _TOL or abs(p[1]) > _TOL or p[2] <= 0:
            raise ModelError(f"{label}'s point mass must lie on +z of its body; found {p.tolist()}")
    if not np.allclose(model.opt.gravity[:2], 0, atol=_TOL) or model.opt.gravity[2] > 0:
        raise ModelError(f"gravity must point along -z; found {model.opt.gravity.tolist()}")
    if model.nu != 2:
        raise ModelError(f"expected 2 actuators (one per joint); found nu={model.nu}")
    targets = sorted(int(j) for j in model.actuator_trnid[:, 0])
    if targets != [0, 1] or any(t != mujoco.mjtTrn.mjTRN_JOINT for t in model.actuator_trntype):
        raise ModelError(f"each joint must have one joint actuator; found targets {targets}")
    for i in range(2):
        if int(model.actuator_trnid[i, 0]) != i:
            raise ModelError("actuator i must drive joint i (shoulder first, then elbow)")


def load_model(
    path: str | Path | None = None,
    *,
    gravity: float | None = None,
    timestep: float | None = None,
    integrator: str | None = None,
) -> mujoco.MjModel:
    """Load and check the arm's MJCF, optionally overriding options for one run.

    Args:
        path: MJCF file; defaults to ``models/twolink.xml``.
        gravity: magnitude of g [m/s^2], pointing down; None keeps the file's value.
        timestep: physics timestep [s]; None keeps the file's value.
        integrator: one of ``INTEGRATORS``; None keeps the file's value.

    Raises:
        ModelError: if the file is missing, malformed or not the two-link arm.
        ConfigError: if an override is out of range.
    """
    path = Path(path) if path is not None else DEFAULT_MODEL_PATH
    if not path.is_file():
        raise ModelError(f"MJCF file not found: {path}")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:  # MuJoCo raises ValueError on parse/compile errors
        raise ModelError(f"could not load MJCF {path}: {exc}") from exc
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

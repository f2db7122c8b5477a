"""The paper's controller: one-step MPC on each joint, through feedback linearization (eq. 8).

    v = k3 θd - k1 θ - k2 θ̇          (per joint, eq. 15)
    τ = M(θ) v + C(θ, θ̇) + G(θ)      (eq. 8)

The simulation loop calls a controller once per control period on plain floats: a numpy
round-trip per step would cost as much as the physics step itself, and so would a method that
reads a dozen attributes. ``control`` and ``linearizing_torque`` are therefore closures over
the constants, built once in ``__post_init__`` (about 0.5 µs a call against 6 µs for an RK4
step); they are tested against the batched functions of :mod:`twolink_mj.plant.dynamics`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Protocol

from twolink_mj.control.design import JointDesign
from twolink_mj.plant.dynamics import CORIOLIS_VARIANTS, CoriolisVariant, float_terms
from twolink_mj.errors import ConfigError
from twolink_mj.plant.mjcf import ArmParams
from twolink_mj.validate import pair

ControlFn = Callable[[float, float, float, float], tuple[float, float, float, float]]
TorqueFn = Callable[[float, float, float, float, float, float], tuple[float, float]]


class Controller(Protocol):
    """What the simulation loop needs from a controller.

    Attributes:
        params: the controller's nominal arm model.
        control: (q1, q2, q̇1, q̇2) -> (τ1, τ2, v1, v2): the torques to apply [N m] and the
            synthetic accelerations [rad/s^2] they were built from (NaN where a controller has
            none), for angles [rad] and rates [rad/s]. A method or a callable attribute.
        linearizing_torque: (q1, q2, q̇1, q̇2, v1, v2) -> (τ1, τ2) = M v + C + G [N m]; used
            only when the hold is on v rather than on τ.
    """

    @property
    def params(self) -> ArmParams:
        """The controller's nominal arm model."""
        ...

    @property
    def control(self) -> ControlFn:
        """The control law on floats."""
        ...

    @property
    def linearizing_torque(self) -> TorqueFn:
        """τ = M v + C + G on floats."""
        ...


def linearizing_torque_fn(p: ArmParams, variant: CoriolisVariant = "lagrangian") -> TorqueFn:
    """τ = M(q) v + C(q, q̇) + G(q) on floats (eq. 8), over :func:`dynamics.float_terms`."""
    terms = float_terms(p, variant)

    def torque(
        q1: float, q2: float, w1: float, w2: float, v1: float, v2: float
    ) -> tuple[float, float]:
        m11, m12, m22, b1, b2 = terms(q1, q2, w1, w2)
        return m11 * v1 + m12 * v2 + b1, m12 * v1 + m22 * v2 + b2

    return torque


def _control_fn(
    joints: tuple[JointDesign, JointDesign], target: tuple[float, float], torque: TorqueFn
) -> ControlFn:
    """Eq. 15 on each joint, then eq. 8 through ``torque``."""
    j1, j2 = joints
    k1a, k2a, r1 = j1.k1, j1.k2, j1.k3 * target[0]
    k1b, k2b, r2 = j2.k1, j2.k2, j2.k3 * target[1]

    def control(q1: float, q2: float, w1: float, w2: float) -> tuple[float, float, float, float]:
        v1 = r1 - k1a * q1 - k2a * w1
        v2 = r2 - k1b * q2 - k2b * w2
        tau1, tau2 = torque(q1, q2, w1, w2, v1, v2)
        return tau1, tau2, v1, v2

    return control


@dataclasses.dataclass(frozen=True)
class FeedbackLinearizedMPC:
    """One-step MPC per joint on the feedback-linearized arm (the paper's controller).

    Attributes:
        params: the controller's nominal arm model (read from the MJCF).
        joints: the tuned design of joint 1 and of joint 2.
        q_target: desired joint angles θd [rad], (2,).
        coriolis: which C vector the linearization uses (``"lagrangian"`` or ``"printed"``).
        control: the control law on floats (see :class:`Controller`).
        linearizing_torque: τ = M v + C + G on floats (see :class:`Controller`).
    """

    params: ArmParams
    joints: tuple[JointDesign, JointDesign]
    q_target: tuple[float, float]
    coriolis: CoriolisVariant = "lagrangian"
    control: ControlFn = dataclasses.field(init=False, repr=False, compare=False)
    linearizing_torque: TorqueFn = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.joints) != 2:
            raise ConfigError(f"need one JointDesign per joint; got {len(self.joints)}")
        object.__setattr__(self, "q_target", pair("q_target", self.q_target))
        if self.coriolis not in CORIOLIS_VARIANTS:
            raise ConfigError(f"coriolis = {self.coriolis!r}; valid: {CORIOLIS_VARIANTS}")
        torque = linearizing_torque_fn(self.params, self.coriolis)
        object.__setattr__(self, "linearizing_torque", torque)
        object.__setattr__(self, "control", _control_fn(self.joints, self.q_target, torque))

    def synthetic(self, q1: float, q2: float, w1: float, w2: float) -> tuple[float, float]:
        """Eq. 15 on each joint: v [rad/s^2] for angles [rad] and rates [rad/s]."""
        return self.control(q1, q2, w1, w2)[2:]

"""The paper's controller: one-step MPC on each joint, through feedback linearization (eq. 8).

    v = k3 θd - k1 θ - k2 θ̇          (per joint, eq. 15)
    τ = M̂(θ) v + Ĉ(θ, θ̇) + Ĝ(θ)      (eq. 8, on the controller's nominal model)

The closed loop calls a controller once per control period on plain floats: a numpy
round-trip per step would cost as much as the physics step itself, and so would a method that
reads a dozen attributes. ``control`` is therefore a closure over the constants, built once in
``__post_init__`` (about 0.5 µs a call against 6 µs for an RK4 step); it is tested against the
batched functions of :mod:`twolink_mj.plant.dynamics`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

from twolink_mj.control.design import JointDesign
from twolink_mj.control.linearization import linearizing_torque_fn
from twolink_mj.control.protocol import TorqueFn
from twolink_mj.control.vector_law import LawRows, Row
from twolink_mj.errors import ConfigError
from twolink_mj.plant.dynamics import CORIOLIS_VARIANTS, CoriolisVariant, float_constants
from twolink_mj.plant.params import ArmParams
from twolink_mj.validate import pair

LawFn = Callable[[float, float, float, float, float], tuple[float, float, float, float]]


def _control_fn(
    joints: tuple[JointDesign, JointDesign], target: tuple[float, float], torque: TorqueFn
) -> LawFn:
    """Eq. 15 on each joint, then eq. 8 through ``torque``; t is not used (a fixed θd)."""
    j1, j2 = joints
    k1a, k2a, r1 = j1.k1, j1.k2, j1.k3 * target[0]
    k1b, k2b, r2 = j2.k1, j2.k2, j2.k3 * target[1]

    def control(
        t: float, q1: float, q2: float, w1: float, w2: float
    ) -> tuple[float, float, float, float]:
        v1 = r1 - k1a * q1 - k2a * w1
        v2 = r2 - k1b * q2 - k2b * w2
        tau1, tau2 = torque(q1, q2, w1, w2, v1, v2)
        return tau1, tau2, v1, v2

    return control


@dataclasses.dataclass(frozen=True)
class FeedbackLinearizedMPC(LawRows):
    """One-step MPC per joint on the feedback-linearized arm (the paper's controller).

    Implements :class:`~twolink_mj.control.protocol.Controller` and the batch protocol
    (:class:`~twolink_mj.control.vector_law.LawRows`); it keeps no state, so ``reset`` does
    nothing.

    Attributes:
        params: the controller's nominal arm model (read from the MJCF, or believed).
        joints: the tuned design of joint 1 and of joint 2.
        q_target: desired joint angles θd [rad], (2,).
        coriolis: which C vector the linearization uses (``"lagrangian"`` or ``"printed"``).
        control: (t, q1, q2, q̇1, q̇2) -> (τ1, τ2, v1, v2) on floats.
        linearizing_torque: τ = M̂ v + Ĉ + Ĝ on floats, for ``hold="synthetic"``.
    """

    params: ArmParams
    joints: tuple[JointDesign, JointDesign]
    q_target: tuple[float, float]
    coriolis: CoriolisVariant = "lagrangian"
    control: LawFn = dataclasses.field(init=False, repr=False, compare=False)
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

    def reset(self, t0: float, q: tuple[float, float], qdot: tuple[float, float]) -> None:
        """Nothing to reset: the law is static."""

    def law_row(self) -> Row | None:
        """Its row of :class:`~twolink_mj.control.vector_law.VectorLaw` (the batch protocol).

        None when a subclass builds its law otherwise (its own ``__post_init__``).
        """
        if type(self).__post_init__ is not FeedbackLinearizedMPC.__post_init__:
            return None
        j1, j2 = self.joints
        d1, d2 = self.q_target
        return (
            (j1.k1, j2.k1),
            (j1.k2, j2.k2),
            (j1.k3 * d1, j2.k3 * d2),
            float_constants(self.params),
            self.coriolis == "printed",
            (math.inf, math.inf),
            False,
            (d1, d2),
        )

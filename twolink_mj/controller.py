"""The paper's controller: one-step MPC on each joint, through feedback linearization (eq. 8).

    v = k3 θd - k1 θ - k2 θ̇          (per joint, eq. 15)
    τ = M(θ) v + C(θ, θ̇) + G(θ)      (eq. 8)

The simulation loop calls controllers once per control period on plain floats: a numpy
round-trip per step would cost as much as the physics step itself. The float path here is
tested against the batched functions in :mod:`twolink_mj.dynamics`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Protocol

from twolink_mj.design import JointDesign
from twolink_mj.dynamics import CORIOLIS_VARIANTS, CoriolisVariant
from twolink_mj.errors import ConfigError
from twolink_mj.model import ArmParams
from twolink_mj.validate import pair


class Controller(Protocol):
    """What the simulation loop needs from a controller.

    ``control`` maps the measured state to (τ1, τ2, v1, v2): the torques to apply [N m] and the
    synthetic (outer-loop) accelerations [rad/s^2] they were built from (NaN where a controller
    has none). ``linearizing_torque`` turns a held v into the torque at another state; it is
    used only when the hold is on v rather than on τ.
    """

    params: ArmParams

    def control(self, q1: float, q2: float, w1: float, w2: float) -> tuple[float, float, float, float]:
        """Torques and synthetic controls for the measured state (angles [rad], rates [rad/s])."""
        ...

    def linearizing_torque(
        self, q1: float, q2: float, w1: float, w2: float, v1: float, v2: float
    ) -> tuple[float, float]:
        """τ = M v + C + G at the given state [N m]."""
        ...


@dataclasses.dataclass(frozen=True)
class FeedbackLinearizedMPC:
    """One-step MPC per joint on the feedback-linearized arm (the paper's controller).

    Attributes:
        params: the controller's nominal arm model (read from the MJCF).
        joints: the tuned design of joint 1 and of joint 2.
        q_target: desired joint angles θd [rad], (2,).
        coriolis: which C vector the linearization uses (``"lagrangian"`` or ``"printed"``).
    """

    params: ArmParams
    joints: tuple[JointDesign, JointDesign]
    q_target: tuple[float, float]
    coriolis: CoriolisVariant = "lagrangian"
    # Constants of the float path, derived from params in __post_init__.
    _a: float = dataclasses.field(init=False, repr=False, compare=False)
    _b: float = dataclasses.field(init=False, repr=False, compare=False)
    _d4: float = dataclasses.field(init=False, repr=False, compare=False)
    _g1: float = dataclasses.field(init=False, repr=False, compare=False)
    _g2: float = dataclasses.field(init=False, repr=False, compare=False)
    _printed: bool = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.joints) != 2:
            raise ConfigError(f"need one JointDesign per joint; got {len(self.joints)}")
        object.__setattr__(self, "q_target", pair("q_target", self.q_target))
        if self.coriolis not in CORIOLIS_VARIANTS:
            raise ConfigError(f"coriolis = {self.coriolis!r}; valid: {CORIOLIS_VARIANTS}")
        p = self.params
        object.__setattr__(self, "_a", (p.m1 + p.m2) * p.l1**2 + p.m2 * p.l2**2)
        object.__setattr__(self, "_b", p.m2 * p.l1 * p.l2)
        object.__setattr__(self, "_d4", p.m2 * p.l2**2)
        object.__setattr__(self, "_g1", (p.m1 + p.m2) * p.g * p.l1)
        object.__setattr__(self, "_g2", p.m2 * p.g * p.l2)
        object.__setattr__(self, "_printed", self.coriolis == "printed")

    def synthetic(self, q1: float, q2: float, w1: float, w2: float) -> tuple[float, float]:
        """Eq. 15 on each joint: v [rad/s^2] for angles [rad] and rates [rad/s]."""
        j1, j2 = self.joints
        d1, d2 = self.q_target
        return (
            j1.k3 * d1 - j1.k1 * q1 - j1.k2 * w1,
            j2.k3 * d2 - j2.k1 * q2 - j2.k2 * w2,
        )

    def linearizing_torque(
        self, q1: float, q2: float, w1: float, w2: float, v1: float, v2: float
    ) -> tuple[float, float]:
        """Eq. 8: τ = M(q) v + C(q, q̇) + G(q) [N m]."""
        c2 = math.cos(q2)
        bc = self._b * c2
        d4 = self._d4
        h = self._b * math.sin(q2)
        if self._printed:
            c_1 = -h * (2.0 * w1 * w2 + w1 * w1)
            c_2 = -h * w1 * w2
        else:
            c_1 = -h * (2.0 * w1 * w2 + w2 * w2)
            c_2 = h * w1 * w1
        s12 = math.sin(q1 + q2)
        g_2 = -self._g2 * s12
        g_1 = -self._g1 * math.sin(q1) + g_2
        tau1 = (self._a + 2.0 * bc) * v1 + (d4 + bc) * v2 + c_1 + g_1
        tau2 = (d4 + bc) * v1 + d4 * v2 + c_2 + g_2
        return tau1, tau2

    def control(self, q1: float, q2: float, w1: float, w2: float) -> tuple[float, float, float, float]:
        """Torques [N m] and synthetic controls [rad/s^2] for the measured state."""
        v1, v2 = self.synthetic(q1, q2, w1, w2)
        tau1, tau2 = self.linearizing_torque(q1, q2, w1, w2, v1, v2)
        return tau1, tau2, v1, v2

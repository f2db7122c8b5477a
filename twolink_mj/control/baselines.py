"""Baseline controllers on the feedback-linearized arm, each with plain torque clipping.

All three are the linear law v = k3 θd - k1 θ - k2 θ̇ per joint, τ = M v + C + G clipped to the
box: :func:`one_step_clipped` (the paper's eq. 15), :func:`lq_controller` (continuous LQ) and
:func:`computed_torque_pd`. Their gains (:func:`design_gains`, :func:`lq_gains`,
:func:`pd_gains`) serve their tracking versions too (:mod:`twolink_mj.control.tracking`).
``control`` returns the v the clipped τ realizes. Derivations: ``docs/controllers.md`` ("The
baselines").
"""

from __future__ import annotations

import math
import time

from twolink_mj.control.boxed import BoxedController
from twolink_mj.control.design import JointDesign
from twolink_mj.control.vector_law import LawRows, Row
from twolink_mj.errors import ConfigError
from twolink_mj.plant.dynamics import float_constants
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.torque_box import TauMax
from twolink_mj.validate import finite, non_negative, positive

# Defaults of the baselines (their rationale is in the module docstring and the README).
LQ_Q_E = 1.0
LQ_Q_D = 1.0 / 16.0
LQ_R = 1.0 / 256.0
PD_W = 4.0
PD_ZETA = 1.0

Gain = tuple[float, float, float]
Gains = tuple[Gain, Gain]
"""(k1 [1/s^2], k2 [1/s], k3 [1/s^2]) of joint 1 and of joint 2."""


def check_gains(gains: Gains) -> Gains:
    """``gains`` as floats, each k1 and k2 > 0 and k3 finite; ConfigError naming a bad one."""
    if len(gains) != 2 or any(len(g) != 3 for g in gains):
        raise ConfigError(f"gains must be ((k1, k2, k3), (k1, k2, k3)); got {gains!r}")
    g1, g2 = (
        (positive(f"k1[{i}]", g[0]), positive(f"k2[{i}]", g[1]), finite(f"k3[{i}]", g[2]))
        for i, g in enumerate(gains)
    )
    return g1, g2


def design_gains(joints: tuple[JointDesign, JointDesign]) -> Gains:
    """(k1, k2, k3) of each joint's one-step design (the paper's eq. 15)."""
    a, b = joints
    return (a.k1, a.k2, a.k3), (b.k1, b.k2, b.k3)


class LinearLawController(LawRows, BoxedController):
    """v = k3 θd - k1 θ - k2 θ̇ per joint, τ = M v + C + G, clipped to the torque box.

    Implements :class:`~twolink_mj.control.protocol.Controller`, ``Logged`` and the batch
    protocol (:class:`~twolink_mj.control.vector_law.LawRows`).

    Attributes:
        params: the controller's nominal arm model.
        gains: (k1 [1/s^2], k2 [1/s], k3 [1/s^2]) of joint 1 and of joint 2.
        q_target: desired joint angles θd [rad], (2,).
        limits: the torque box, or None.
        log: the per-call log.
    """

    def __init__(
        self,
        params: ArmParams,
        gains: Gains,
        q_target: tuple[float, float],
        *,
        tau_max: TauMax = None,
    ) -> None:
        super().__init__(params, q_target, tau_max)
        self.gains = check_gains(gains)

    def control(
        self, t: float, q1: float, q2: float, w1: float, w2: float
    ) -> tuple[float, float, float, float]:
        """Torques [N m] and the synthetic controls they realize [rad/s^2]."""
        start = time.perf_counter()
        (a1, a2, a3), (c1, c2, c3) = self.gains
        d1, d2 = self.q_target
        v1 = a3 * d1 - a1 * q1 - a2 * w1
        v2 = c3 * d2 - c1 * q2 - c2 * w2
        return self.apply_law(start, q1, q2, w1, w2, v1, v2)

    def law_row(self) -> Row | None:
        """Its row of :class:`~twolink_mj.control.vector_law.VectorLaw` (the batch protocol).

        None when a subclass changed ``control`` (the law would no longer be this one).
        """
        if type(self).control is not LinearLawController.control:
            return None
        (a1, a2, a3), (b1, b2, b3) = self.gains
        d1, d2 = self.q_target
        box = (math.inf, math.inf) if self.limits is None else self.limits.tau_max
        return (
            (a1, b1),
            (a2, b2),
            (a3 * d1, b3 * d2),
            float_constants(self.params),
            False,
            box,
            self.limits is not None,
            (d1, d2),
        )


def one_step_clipped(
    params: ArmParams,
    joints: tuple[JointDesign, JointDesign],
    q_target: tuple[float, float],
    *,
    tau_max: TauMax = None,
) -> LinearLawController:
    """The paper's one-step MPC (eq. 15 with each joint's design), torque clipped to the box."""
    return LinearLawController(params, design_gains(joints), q_target, tau_max=tau_max)


def lq_gains(q_e: float, q_d: float, r: float) -> Gain:
    """(k1, k2, k3) of continuous LQ on θ̈ = v with cost ∫ q_e e² + q_d ė² + r v² dt.

    Args:
        q_e: weight of the angle error [1/rad^2], > 0.
        q_d: weight of the rate [s^2/rad^2], >= 0.
        r: weight of v [s^4/rad^2], > 0.
    """
    q_e = positive("LQ q_e", q_e)
    q_d = non_negative("LQ q_d", q_d)
    r = positive("LQ r", r)
    k1 = math.sqrt(q_e / r)
    k2 = math.sqrt(q_d / r + 2.0 * k1)
    return k1, k2, k1


def pd_gains(w: float, zeta: float) -> Gain:
    """(k1, k2, k3) of computed-torque PD: kp = w² [1/s^2], kd = 2 ζ w [1/s], k3 = kp.

    Args:
        w: natural frequency [rad/s], > 0.
        zeta: damping ratio, > 0.
    """
    w = positive("PD w", w)
    zeta = positive("PD zeta", zeta)
    return w * w, 2.0 * zeta * w, w * w


def lq_controller(
    params: ArmParams,
    q_target: tuple[float, float],
    *,
    q_e: float = LQ_Q_E,
    q_d: float = LQ_Q_D,
    r: float = LQ_R,
    tau_max: TauMax = None,
) -> LinearLawController:
    """LQ on each feedback-linearized joint (:func:`lq_gains`), torque clipped to the box.

    The defaults give k1 = 16 1/s^2 (w0 = 4 rad/s, as the paper's chosen design) and
    k2 = √48 ≈ 6.93 1/s (ζ ≈ 0.87).
    """
    g = lq_gains(q_e, q_d, r)
    return LinearLawController(params, (g, g), q_target, tau_max=tau_max)


def computed_torque_pd(
    params: ArmParams,
    q_target: tuple[float, float],
    *,
    w: float = PD_W,
    zeta: float = PD_ZETA,
    tau_max: TauMax = None,
) -> LinearLawController:
    """Computed-torque PD, kp = w² [1/s^2] and kd = 2 ζ w [1/s], torque clipped to the box."""
    g = pd_gains(w, zeta)
    return LinearLawController(params, (g, g), q_target, tau_max=tau_max)

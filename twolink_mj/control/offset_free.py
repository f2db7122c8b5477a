"""Offset-free control of the feedback-linearized arm: a disturbance estimate or an integral.

Three :class:`~twolink_mj.control.boxed.BoxedController` laws remove the steady offset that a
model error leaves: :class:`OffsetFreeOneStep` (eq. 15 minus the observer's d̂),
:class:`OffsetFreeMPC` (the constrained MPC on θ̈ = v + d̂) and :class:`LQIController` (LQ with
integral action and conditional integration). Their laws and anti-windup are in
``docs/controllers.md`` ("Offset-free control") and ``docs/robustness.md``.
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.linalg import solve_continuous_are

from twolink_mj.control.baselines import LQ_Q_D, LQ_Q_E, LQ_R, LinearLawController
from twolink_mj.control.boxed import BoxedController
from twolink_mj.control.design import JointDesign
from twolink_mj.control.mpc_problem import MPCSpec
from twolink_mj.control.mpc_qp import ConstrainedMPC, ConstraintModel, QPSolverName
from twolink_mj.control.observer import (
    DisturbanceObserver,
    Estimate,
    Feedback,
    ObserverDesign,
    check_feedback,
)
from twolink_mj.errors import ConfigError
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.torque_box import TauMax
from twolink_mj.validate import non_negative, positive

# LQI's integral weight: with LQ's defaults it places the poles at -4 and -2√2 ± 2√2 j [rad/s],
# the paper's chosen design (w0 = 4 rad/s, ζ = √2/2) plus an integrator pole at -w0.
LQI_Q_I = 16.0
# LQI integrates a joint's error only within this distance of θd [rad] (conditional
# integration): a step of π would otherwise charge the integral during the whole transient.
LQI_BAND = 0.2

TauMax = TauMax


class _Observed:
    """The observer and the state source shared by the observer-based laws."""

    observer: DisturbanceObserver
    feedback: Feedback

    def _setup_observer(self, observer: ObserverDesign | None, feedback: str) -> None:
        self.observer = DisturbanceObserver(observer)
        self.feedback = check_feedback(feedback)

    def _observe(
        self, t: float, q1: float, q2: float, w1: float, w2: float
    ) -> tuple[float, float, float, float, Estimate]:
        """The state the law feeds back, and the estimate."""
        est = self.observer.update(t, q1, q2)
        if self.feedback == "observer":
            (q1, q2), (w1, w2) = est.q, est.qdot
        return q1, q2, w1, w2, est

    @property
    def disturbance_estimate(self) -> tuple[float, float]:
        """d̂ [rad/s^2] of the latest call, (2,)."""
        return self.observer.estimate.d


class OffsetFreeOneStep(_Observed, LinearLawController):
    """The paper's one-step law with the observer's disturbance estimate removed.

    v = k3 θd - k1 θ - k2 θ̇ - d̂ per joint, τ = M̂ v + Ĉ + Ĝ, clipped to the box; the observer
    is fed the v that the clipped torque realizes.

    Attributes:
        gains: (k1 [1/s^2], k2 [1/s], k3 [1/s^2]) of joint 1 and of joint 2.
        observer: the disturbance observer.
        feedback: ``"measured"`` or ``"observer"`` (the state the law feeds back).
    """

    def __init__(
        self,
        params: ArmParams,
        gains: tuple[tuple[float, float, float], tuple[float, float, float]],
        q_target: tuple[float, float],
        *,
        tau_max: TauMax = None,
        observer: ObserverDesign | None = None,
        feedback: Feedback = "measured",
    ) -> None:
        super().__init__(params, gains, q_target, tau_max=tau_max)
        self._setup_observer(observer, feedback)
        (a1, a2, a3), (c1, c2, c3) = self.gains
        self._law = (a1, a2, a3 * self.q_target[0], c1, c2, c3 * self.q_target[1])

    def reset(self, t0: float, q: tuple[float, float], qdot: tuple[float, float]) -> None:
        """Forget the log and restart the observer at (q [rad], qdot [rad/s], d̂ = 0)."""
        super().reset(t0, q, qdot)
        self.observer.reset(q, qdot)

    def control(
        self, t: float, q1: float, q2: float, w1: float, w2: float
    ) -> tuple[float, float, float, float]:
        """Torques [N m] and the synthetic controls they realize [rad/s^2]."""
        start = time.perf_counter()
        q1, q2, w1, w2, est = self._observe(t, q1, q2, w1, w2)
        a1, a2, r1, c1, c2, r2 = self._law
        v1 = r1 - a1 * q1 - a2 * w1 - est.d[0]
        v2 = r2 - c1 * q2 - c2 * w2 - est.d[1]
        out = self.apply_law(start, q1, q2, w1, w2, v1, v2)
        self.observer.hold(out[2], out[3])
        return out


def one_step_offset_free(
    params: ArmParams,
    joints: tuple[JointDesign, JointDesign],
    q_target: tuple[float, float],
    *,
    tau_max: TauMax = None,
    observer: ObserverDesign | None = None,
    feedback: Feedback = "measured",
) -> OffsetFreeOneStep:
    """The paper's one-step MPC (eq. 15, each joint's design), offset-free, clipped to the box."""
    if len(joints) != 2:
        raise ConfigError(f"need one JointDesign per joint; got {len(joints)}")
    j1, j2 = joints
    return OffsetFreeOneStep(
        params,
        ((j1.k1, j1.k2, j1.k3), (j2.k1, j2.k2, j2.k3)),
        q_target,
        tau_max=tau_max,
        observer=observer,
        feedback=feedback,
    )


class OffsetFreeMPC(_Observed, ConstrainedMPC):
    """The N-step constrained MPC on θ̈ = v + d̂, its target shifted to (θd, 0, v = -d̂).

    Implements :class:`~twolink_mj.control.protocol.Controller` and ``Logged``; everything but
    the observer is :class:`~twolink_mj.control.mpc_qp.ConstrainedMPC`'s.

    Attributes:
        observer: the disturbance observer.
        feedback: ``"measured"`` or ``"observer"`` (the state the MPC starts from).
    """

    def __init__(
        self,
        params: ArmParams,
        spec: MPCSpec,
        q_target: tuple[float, float],
        *,
        tau_max: TauMax = None,
        constraints: ConstraintModel = "frozen",
        qdot_max: float | None = None,
        observer: ObserverDesign | None = None,
        feedback: Feedback = "measured",
        qp_solver: QPSolverName = "daqp",
        eps: float = 1e-7,
        max_iter: int = 4000,
    ) -> None:
        super().__init__(
            params,
            spec,
            q_target,
            tau_max=tau_max,
            constraints=constraints,
            qdot_max=qdot_max,
            qp_solver=qp_solver,
            eps=eps,
            max_iter=max_iter,
        )
        self._setup_observer(observer, feedback)

    def reset(self, t0: float, q: tuple[float, float], qdot: tuple[float, float]) -> None:
        """Forget the log, plan and warm start; restart the observer at (q, qdot, d̂ = 0)."""
        super().reset(t0, q, qdot)
        self.observer.reset(q, qdot)

    def control(
        self, t: float, q1: float, q2: float, w1: float, w2: float
    ) -> tuple[float, float, float, float]:
        """Torques [N m] and synthetic controls [rad/s^2] for the measured angles."""
        start = time.perf_counter()
        q1, q2, w1, w2, est = self._observe(t, q1, q2, w1, w2)
        out = self._step(start, q1, q2, w1, w2, est.d)
        self.observer.hold(out[2], out[3])
        return out


def lqi_gains(q_i: float, q_e: float, q_d: float, r: float) -> tuple[float, float, float]:
    """(k_i [1/s^3], k1 [1/s^2], k2 [1/s]) of continuous LQ with integral action on θ̈ = v.

    State (σ, e, ė), σ̇ = e = θ - θd; cost ∫ q_i σ² + q_e e² + q_d ė² + r v² dt; the law is
    v = -k_i σ - k1 e - k2 ė.

    Args:
        q_i: weight of σ² [1/(rad^2 s^2)], > 0.
        q_e: weight of e² [1/rad^2], >= 0.
        q_d: weight of ė² [s^2/rad^2], >= 0.
        r: weight of v² [s^4/rad^2], > 0.
    """
    q_i = positive("LQI q_i", q_i)
    q_e = non_negative("LQI q_e", q_e)
    q_d = non_negative("LQI q_d", q_d)
    r = positive("LQI r", r)
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    b = np.array([[0.0], [0.0], [1.0]])
    p = solve_continuous_are(a, b, np.diag([q_i, q_e, q_d]), np.array([[r]]))
    k = (b.T @ p).ravel() / r
    return float(k[0]), float(k[1]), float(k[2])


class LQIController(_Observed, BoxedController):
    """LQ with integral action on each linearized joint, conditional integration, clipped.

    v_j = -k_i σ_j - k1 (θj - θdj) - k2 θ̇j, τ = M̂ v + Ĉ + Ĝ clipped to the box. At each call
    σ_j += T (θj - θdj), T the time since the previous call, except while joint j's v was
    clipped at the previous call and the increment would push it further into the box, and
    except while |θj - θdj| > ``integration_band`` (conditional integration, both). The
    observer only supplies (θ̂, θ̇̂) with ``feedback="observer"``; its d̂ is not used.

    Attributes:
        gains: (k_i [1/s^3], k1 [1/s^2], k2 [1/s]), both joints.
        integral: σ [rad s], (2,), the integral state after the latest call.
        integration_band: |e| [rad] beyond which σ is not integrated (``math.inf``: always).
        observer: the observer (for ``feedback="observer"``).
        feedback: ``"measured"`` or ``"observer"``.
    """

    def __init__(
        self,
        params: ArmParams,
        q_target: tuple[float, float],
        *,
        q_i: float = LQI_Q_I,
        q_e: float = LQ_Q_E,
        q_d: float = LQ_Q_D,
        r: float = LQ_R,
        tau_max: TauMax = None,
        observer: ObserverDesign | None = None,
        feedback: Feedback = "measured",
        integration_band: float = LQI_BAND,
    ) -> None:
        super().__init__(params, q_target, tau_max)
        self.gains = lqi_gains(q_i, q_e, q_d, r)
        if not integration_band == math.inf:
            positive("LQI integration_band", integration_band)
        self.integration_band = float(integration_band)
        self._setup_observer(observer, feedback)
        self._reset_integral()

    def _reset_integral(self) -> None:
        self.integral = (0.0, 0.0)
        self._t: float | None = None
        self._excess = (0.0, 0.0)

    def reset(self, t0: float, q: tuple[float, float], qdot: tuple[float, float]) -> None:
        """Forget the log, zero the integral, restart the observer."""
        super().reset(t0, q, qdot)
        self._reset_integral()
        self.observer.reset(q, qdot)

    @property
    def disturbance_estimate(self) -> tuple[float, float]:
        """k_i σ [rad/s^2], (2,): the d that the integral balances at rest."""
        ki = self.gains[0]
        return ki * self.integral[0], ki * self.integral[1]

    def control(
        self, t: float, q1: float, q2: float, w1: float, w2: float
    ) -> tuple[float, float, float, float]:
        """Torques [N m] and the synthetic controls they realize [rad/s^2]."""
        start = time.perf_counter()
        if self.feedback == "observer":
            q1, q2, w1, w2, _ = self._observe(t, q1, q2, w1, w2)
        ki, k1, k2 = self.gains
        e1, e2 = q1 - self.q_target[0], q2 - self.q_target[1]
        s1, s2 = self.integral
        if self._t is not None:
            period = t - self._t
            x1, x2 = self._excess
            band = self.integration_band
            # Integrate near θd only, and not while the box clipped v and -k_i Δσ would push
            # the same way.
            if abs(e1) <= band and not (x1 * e1 < 0.0):
                s1 += period * e1
            if abs(e2) <= band and not (x2 * e2 < 0.0):
                s2 += period * e2
            self.integral = (s1, s2)
        self._t = float(t)
        v1 = -ki * s1 - k1 * e1 - k2 * w1
        v2 = -ki * s2 - k1 * e2 - k2 * w2
        out = self.apply_law(start, q1, q2, w1, w2, v1, v2)
        # Requested minus realized v: > 0 where the box took some of a positive request away.
        self._excess = (v1 - out[2], v2 - out[3])
        self.observer.hold(out[2], out[3])
        return out

"""Tracking versions of the controllers: a moving reference θd(t) instead of a set point.

:class:`TrackingLaw` (:func:`one_step_tracking`, :func:`lq_tracking`, :func:`ct_pd_tracking`,
with the gains of :mod:`twolink_mj.control.baselines`) is the linear law on the error with the
feed-forward θ̈d; :class:`PreviewMPC` is the N-step MPC with the reference previewed over its
horizon; the NMPC's is :mod:`twolink_mj.control.tracking_nmpc`. Each respects the torque box as
its set-point version does. The derivations are in ``docs/tracking.md``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from twolink_mj.control.baselines import (
    LQ_Q_D,
    LQ_Q_E,
    LQ_R,
    PD_W,
    PD_ZETA,
    Gains,
    check_gains,
    design_gains,
    lq_gains,
    pd_gains,
)
from twolink_mj.control.boxed import BoxedController
from twolink_mj.control.design import JointDesign
from twolink_mj.control.mpc_problem import MPCSpec, prediction_matrices
from twolink_mj.control.mpc_qp import ConstrainedMPC, ConstraintModel, QPSolverName
from twolink_mj.control.reference import Reference
from twolink_mj.errors import ConfigError
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.torque_box import TauMax

Array = NDArray[np.float64]


def check_reference(reference: Any) -> Reference:
    """``reference`` if it is a :class:`Reference`; ConfigError otherwise."""
    if not isinstance(reference, Reference):
        raise ConfigError(
            f"reference = {reference!r} must be a Reference (twolink_mj.control.reference)"
        )
    return reference


def reference_start(reference: Reference) -> tuple[float, float]:
    """θd(0) [rad], the target a controller starts from."""
    q1, q2, *_ = reference.at(0.0)
    return q1, q2


class TrackingLaw(BoxedController):
    """v = f θ̈d + k2 θ̇d + k3 θd - k1 θ - k2 θ̇ per joint, τ = M v + C + G, clipped to the box.

    Implements :class:`~twolink_mj.control.protocol.Controller` and ``Logged``.

    Attributes:
        params: the controller's nominal arm model.
        reference: θd(t) and its derivatives.
        gains: (k1 [1/s^2], k2 [1/s], k3 [1/s^2]) of joint 1 and of joint 2.
        feedforward: f = 1 (True) or 0 (False, the ablation).
        limits: the torque box, or None.
        log: the per-call log.
    """

    def __init__(
        self,
        params: ArmParams,
        gains: Gains,
        reference: Reference,
        *,
        tau_max: TauMax = None,
        feedforward: bool = True,
    ) -> None:
        self.reference = check_reference(reference)
        super().__init__(params, reference_start(self.reference), tau_max)
        self.gains = check_gains(gains)
        self.feedforward = bool(feedforward)
        self._at = self.reference.at
        self._ff = 1.0 if self.feedforward else 0.0

    def control(
        self, t: float, q1: float, q2: float, w1: float, w2: float
    ) -> tuple[float, float, float, float]:
        """Torques [N m] and the synthetic controls they realize [rad/s^2]."""
        start = time.perf_counter()
        (a1, a2, a3), (c1, c2, c3) = self.gains
        d1, d2, e1, e2, f1, f2 = self._at(t)
        ff = self._ff
        v1 = ff * f1 + a2 * e1 + a3 * d1 - a1 * q1 - a2 * w1
        v2 = ff * f2 + c2 * e2 + c3 * d2 - c1 * q2 - c2 * w2
        return self.apply_law(start, q1, q2, w1, w2, v1, v2)


def one_step_tracking(
    params: ArmParams,
    joints: tuple[JointDesign, JointDesign],
    reference: Reference,
    *,
    tau_max: TauMax = None,
    feedforward: bool = True,
) -> TrackingLaw:
    """The paper's one-step MPC re-derived for a moving θd (``docs/tracking.md``), clipped."""
    return TrackingLaw(
        params, design_gains(joints), reference, tau_max=tau_max, feedforward=feedforward
    )


def lq_tracking(
    params: ArmParams,
    reference: Reference,
    *,
    q_e: float = LQ_Q_E,
    q_d: float = LQ_Q_D,
    r: float = LQ_R,
    tau_max: TauMax = None,
) -> TrackingLaw:
    """LQ on each linearized joint's error (:func:`~twolink_mj.control.baselines.lq_gains`).

    With u = v - θ̈d the error e = θ - θd is the same double integrator, so the set point's
    LQ gains are optimal for the error, and v = θ̈d + u is the feed-forward.
    """
    g = lq_gains(q_e, q_d, r)
    return TrackingLaw(params, (g, g), reference, tau_max=tau_max)


def ct_pd_tracking(
    params: ArmParams,
    reference: Reference,
    *,
    w: float = PD_W,
    zeta: float = PD_ZETA,
    tau_max: TauMax = None,
) -> TrackingLaw:
    """Computed-torque PD with feed-forward: v = θ̈d + kd (θ̇d - θ̇) + kp (θd - θ), clipped."""
    g = pd_gains(w, zeta)
    return TrackingLaw(params, (g, g), reference, tau_max=tau_max)


class PreviewMPC(ConstrainedMPC):
    """The N-step MPC with the reference previewed over its horizon, torque box in the QP.

    The moves are deviations from the reference's acceleration, v_k = a_k + u_k: the
    feed-forward acts over the whole horizon (each of its N steps), and the QP chooses the
    Nu deviations u (the last held), as :class:`ConstrainedMPC` chooses its moves. Per joint,
    with ξ = (θ - θd(t), θ̇) now, a_k = (θ̇d(t + (k+1)δ) - θ̇d(t + kδ)) / δ the mean previewed
    acceleration of step k and ΔR the previewed reference relative to θd(t), rows k = 1..N
    of (θd(t + kδ) - θd(t), θ̇d(t + kδ)),

        J = (f + S_u u)ᵀ Q (f + S_u u) + r Σ u_k²,   f = S_x ξ + S_a a - ΔR,

    where S_a (2N, N) is the forced response to one move per step. The Hessian is the set
    point's; the gradient is 2 S_uᵀ Q f. The applied move is v = θ̈d(t) + u_0: the
    reference's acceleration now, which the 1 ms hold follows, plus the first deviation.
    The torque box is M (θ̈d(t) + u) + b within ±τmax (the box of the current state, shifted
    by the applied feed-forward, for every block). On a constant reference it is
    :class:`ConstrainedMPC` (tested). ``q_target`` holds θd at the last call.

    Attributes:
        reference: θd(t) and its derivatives.
    """

    def __init__(
        self,
        params: ArmParams,
        spec: MPCSpec,
        reference: Reference,
        *,
        tau_max: TauMax = None,
        constraints: ConstraintModel = "frozen",
        qp_solver: QPSolverName = "daqp",
        eps: float = 1e-7,
        max_iter: int = 4000,
    ) -> None:
        self.reference = check_reference(reference)
        super().__init__(
            params,
            spec,
            reference_start(self.reference),
            tau_max=tau_max,
            constraints=constraints,
            qp_solver=qp_solver,
            eps=eps,
            max_iter=max_iter,
        )
        p = self.problem
        n, nu = spec.horizon, spec.control_horizon
        diag = np.empty(2 * n)
        diag[0::2] = spec.q_e
        diag[1::2] = spec.q_d
        diag[-2:] = (spec.p_e, spec.p_d)
        self._suq = p.su.T * diag  # S_uᵀ Q, (Nu, 2N)
        full = MPCSpec(horizon=n, control_horizon=n, step=spec.step)
        self._sa = prediction_matrices(full)[1]  # S_a, (2N, N)
        self._h_inv = np.linalg.inv(p.hessian)
        self._offsets = spec.step * np.arange(n + 1)
        self._nu = nu

    def control(
        self, t: float, q1: float, q2: float, w1: float, w2: float
    ) -> tuple[float, float, float, float]:
        """Torques [N m] and synthetic controls [rad/s^2] for the measured state at t [s]."""
        start = time.perf_counter()
        r, rd, rdd = self.reference.sample(t + self._offsets)
        d1, d2 = float(r[0, 0]), float(r[0, 1])
        self.q_target = (d1, d2)
        xi1 = np.array((q1 - d1, w1))
        xi2 = np.array((q2 - d2, w2))
        p = self.problem
        lin = np.empty(self._n_moves)
        # The previewed accelerations: the mean of θ̈d over each step, Δθ̇d / δ, so that the
        # prediction of the reference itself reproduces its rates at the nodes exactly.
        acc = np.diff(rd, axis=0) / self.problem.spec.step
        for j, xi in ((0, xi1), (1, xi2)):
            f = p.sx @ xi + self._sa @ acc[:, j]
            f[0::2] -= r[1:, j] - r[0, j]
            f[1::2] -= rd[1:, j]
            lin[j::2] = self._suq @ f
        z_free = np.empty(self._n_moves)
        z_free[0::2] = -(self._h_inv @ lin[0::2])
        z_free[1::2] = -(self._h_inv @ lin[1::2])
        a1, a2 = float(rdd[0, 0]), float(rdd[0, 1])
        status, iterations, fallback = "inactive", 0, False
        if not self._n_rows:
            z = z_free
            terms = self._terms(q1, q2, w1, w2)
        else:
            # Moves u = v - a_0: M v + b = M u + (b + M a_0), the offset-free MPC's shift.
            a, lo, hi, terms = self._rows(q1, q2, w1, w2, xi1, xi2, (-a1, -a2))
            az = a @ z_free
            if np.all(az <= hi) and np.all(az >= lo):
                z = z_free
                self._last = None
            else:
                z, status, iterations, fallback = self._solve(
                    a, lo, hi, xi1, xi2, z_free, gradient=2.0 * lin
                )
        if np.all(np.isfinite(z)):
            plan = z.copy()
            plan[0::2] += acc[: self._nu, 0]
            plan[1::2] += acc[: self._nu, 1]
            self._plan = plan
        m11, m12, m22, b1, b2 = terms
        v1, v2 = a1 + float(z[0]), a2 + float(z[1])
        tau1 = m11 * v1 + m12 * v2 + b1
        tau2 = m12 * v1 + m22 * v2 + b2
        return self.finish(
            start, terms, tau1, tau2, v1, v2, status, fallback=fallback, iterations=iterations
        )

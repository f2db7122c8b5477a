"""What the comparison controllers share: a nominal model, a target, a torque box and a log.

Every comparison controller (:mod:`~twolink_mj.control.baselines`,
:mod:`~twolink_mj.control.mpc_qp`, :mod:`~twolink_mj.control.nmpc`) is a
:class:`BoxedController`: it computes a torque its own way, then :meth:`BoxedController.finish`
measures how far that torque went past the box, clips it, and logs the call. They implement
both :class:`~twolink_mj.control.protocol.Controller` and
:class:`~twolink_mj.control.protocol.Logged`.
"""

from __future__ import annotations

import time

from twolink_mj.control.linearization import ArmTerms
from twolink_mj.control.log import ControlLog, ControlRecord
from twolink_mj.control.saturation import AT_LIMIT_TOL, saturate
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.torque_box import TauMax, TorqueLimits
from twolink_mj.validate import pair


class BoxedController:
    """Base of the comparison controllers.

    Attributes:
        params: the controller's nominal arm model.
        q_target: desired joint angles θd [rad], (2,).
        limits: the torque box, or None.
        log: the per-call log (one entry per ``control`` call since the last ``reset``).
        linearizing_torque: τ = M̂ v + Ĉ + Ĝ on floats, for ``hold="synthetic"``.
    """

    def __init__(
        self,
        params: ArmParams,
        q_target: tuple[float, float],
        tau_max: TauMax,
    ) -> None:
        self.params = params
        self.q_target = pair("q_target", q_target)
        self.limits = TorqueLimits.of(tau_max)
        self.log = ControlLog()
        self._terms = ArmTerms(params)
        self.linearizing_torque = self._terms.torque

    def reset(self, t0: float, q: tuple[float, float], qdot: tuple[float, float]) -> None:
        """Forget the log and any solver state (before a new run)."""
        self.log.clear()
        self._reset_state()

    def _reset_state(self) -> None:
        """Forget what a subclass carries from call to call (warm starts, plans)."""

    def control_record(self) -> ControlRecord:
        """The frozen log of the calls since the last ``reset``."""
        return self.log.freeze()

    def apply_law(
        self,
        start: float,
        q1: float,
        q2: float,
        w1: float,
        w2: float,
        v1: float,
        v2: float,
    ) -> tuple[float, float, float, float]:
        """τ = M̂ v + Ĉ + Ĝ at the measured state for a linear law's v, then :meth:`finish`.

        The clip is the law's own (``clipping_is_the_law``): the v it realizes is logged.
        """
        terms = self._terms(q1, q2, w1, w2)
        m11, m12, m22, b1, b2 = terms
        tau1 = m11 * v1 + m12 * v2 + b1
        tau2 = m12 * v1 + m22 * v2 + b2
        return self.finish(start, terms, tau1, tau2, v1, v2, "law", clipping_is_the_law=True)

    def finish(
        self,
        start: float,
        terms: tuple[float, float, float, float, float],
        tau1: float,
        tau2: float,
        v1: float,
        v2: float,
        status: str,
        *,
        fallback: bool = False,
        iterations: int = 0,
        clipping_is_the_law: bool = False,
        at_limit_tol: float = AT_LIMIT_TOL,
    ) -> tuple[float, float, float, float]:
        """Clip (τ1, τ2) [N m] to the box, log the call that began at ``start``, return it.

        Args:
            start: ``time.perf_counter()`` when the call began [s].
            terms: (M11, M12, M22, bias1, bias2) at the measured state.
            tau1: torque of joint 1 before the clip [N m].
            tau2: torque of joint 2 before the clip [N m].
            v1: synthetic control of joint 1 [rad/s^2] (NaN if none).
            v2: synthetic control of joint 2 [rad/s^2].
            status: what produced the torque (see :mod:`twolink_mj.control.log`).
            fallback: the controller's fallback produced it.
            iterations: solver iterations of the call.
            clipping_is_the_law: the clip is part of the law, so its excess is not a solver's
                violation (logged as 0).
            at_limit_tol: distance from the limit that counts as at it [N m].

        Returns:
            (τ1, τ2, v1, v2) after the clip, v realized by the clipped torque.
        """
        excess = (
            0.0
            if self.limits is None or fallback or clipping_is_the_law
            else self.limits.excess(tau1, tau2)
        )
        tau1, tau2, v1, v2, at_limit = saturate(
            terms, self.limits, tau1, tau2, v1, v2, at_limit_tol=at_limit_tol
        )
        self.log.append(
            time.perf_counter() - start,
            status,
            at_limit,
            fallback=fallback,
            iterations=iterations,
            excess=excess,
        )
        return tau1, tau2, v1, v2

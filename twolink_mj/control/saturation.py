"""Respecting the torque box in a controller: clipping, and the v a clipped torque realizes.

The plant enforces the same box in its actuators (:mod:`twolink_mj.plant.torque_box`).
"""

from __future__ import annotations

from twolink_mj.plant.torque_box import TorqueLimits

# A torque counts as "at the limit" within this distance of it [N m].
AT_LIMIT_TOL = 1e-9


def clip(tau: float, limit: float) -> float:
    """τ clipped to [-limit, limit]."""
    return -limit if tau < -limit else (limit if tau > limit else tau)


def realized_v(
    m11: float, m12: float, m22: float, bias1: float, bias2: float, tau1: float, tau2: float
) -> tuple[float, float]:
    """The v with M v + bias = τ: what a torque really asks of the linearized arm [rad/s^2]."""
    r1, r2 = tau1 - bias1, tau2 - bias2
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


def saturate(
    terms: tuple[float, float, float, float, float],
    limits: TorqueLimits | None,
    tau1: float,
    tau2: float,
    v1: float,
    v2: float,
    *,
    at_limit_tol: float = AT_LIMIT_TOL,
) -> tuple[float, float, float, float, tuple[bool, bool]]:
    """Clip (τ1, τ2) to the box and return the v it realizes, and which joints are at the limit.

    Args:
        terms: (M11, M12, M22, bias1, bias2) at the current state, from :class:`ArmTerms`.
        limits: the box, or None (τ and v are returned as given).
        tau1: torque of joint 1 [N m].
        tau2: torque of joint 2 [N m].
        v1: synthetic control of joint 1 [rad/s^2], returned when nothing is clipped.
        v2: synthetic control of joint 2 [rad/s^2].
        at_limit_tol: distance from the limit that still counts as at it [N m].

    Returns:
        (τ1, τ2, v1, v2, (joint 1 at limit, joint 2 at limit)).
    """
    if limits is None:
        return tau1, tau2, v1, v2, (False, False)
    t1, t2 = limits.tau_max
    c1, c2 = clip(tau1, t1), clip(tau2, t2)
    if c1 != tau1 or c2 != tau2:
        v1, v2 = realized_v(*terms, c1, c2)
    return c1, c2, v1, v2, (abs(c1) >= t1 - at_limit_tol, abs(c2) >= t2 - at_limit_tol)

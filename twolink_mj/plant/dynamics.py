"""Analytic rigid-body dynamics of the paper's arm (eq. 6): M(q), C(q, q̇), G(q), kinematics.

Every function is pure in (params, q, q̇) and works on batches: the joint axis is the last one,
so ``q`` may have shape (2,) or (..., 2).

The Coriolis/centrifugal vector is derived from the kinetic energy (eq. 2) by the
Euler-Lagrange equations, with h = M2 L1 L2 sin θ2:

    C = [-h (2 θ̇1 θ̇2 + θ̇2²),  h θ̇1²]

The vector printed in the paper, ``[-h (2 θ̇1 θ̇2 + θ̇1²), -h θ̇1 θ̇2]``, is kept as
``variant="printed"`` for ablations; it agrees with the derived one only when θ̇2 = -θ̇1.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twolink_mj.errors import ConfigError
from twolink_mj.plant.choices import CORIOLIS_VARIANTS as CORIOLIS_VARIANTS
from twolink_mj.plant.choices import CoriolisVariant as CoriolisVariant
from twolink_mj.plant.kinematics import forward, pair
from twolink_mj.plant.params import ArmParams

Array = NDArray[np.float64]
TermsFn = Callable[[float, float, float, float], tuple[float, float, float, float, float]]
# (q1, q2, q̇1, q̇2, v1, v2) -> (τ1, τ2): the same type as control.protocol.TorqueFn.
InverseDynamicsFn = Callable[[float, float, float, float, float, float], tuple[float, float]]


def mass_matrix(p: ArmParams, q: ArrayLike) -> Array:
    """Joint-space inertia matrix M(q).

    Args:
        p: arm parameters.
        q: joint angles [rad], (..., 2).

    Returns:
        M [kg m^2], (..., 2, 2), symmetric positive definite.
    """
    _, q2 = pair(q)
    c2 = np.cos(q2)
    d4 = p.m2 * p.l2**2 * np.ones_like(c2)
    d2 = d4 + p.m2 * p.l1 * p.l2 * c2
    d1 = (p.m1 + p.m2) * p.l1**2 + d4 + 2.0 * p.m2 * p.l1 * p.l2 * c2
    return np.stack([np.stack([d1, d2], -1), np.stack([d2, d4], -1)], -2)


def coriolis(
    p: ArmParams, q: ArrayLike, qdot: ArrayLike, variant: CoriolisVariant = "lagrangian"
) -> Array:
    """Coriolis and centrifugal torques C(q, q̇).

    Args:
        p: arm parameters.
        q: joint angles [rad], (..., 2).
        qdot: joint velocities [rad/s], (..., 2).
        variant: ``"lagrangian"`` (derived, correct) or ``"printed"`` (the paper's eq. 6).

    Returns:
        C [N m], (..., 2).
    """
    _, q2 = pair(q)
    w1, w2 = pair(qdot)
    h = p.m2 * p.l1 * p.l2 * np.sin(q2)
    if variant == "lagrangian":
        return np.stack([-h * (2.0 * w1 * w2 + w2**2), h * w1**2], -1)
    if variant == "printed":
        return np.stack([-h * (2.0 * w1 * w2 + w1**2), -h * w1 * w2], -1)
    raise ConfigError(f"coriolis variant = {variant!r}; valid: {CORIOLIS_VARIANTS}")


def coriolis_matrix(p: ArmParams, q: ArrayLike, qdot: ArrayLike) -> Array:
    """Matrix form C(q, q̇) with C(q, q̇) q̇ = :func:`coriolis` and Ṁ - 2C skew-symmetric.

    Args:
        p: arm parameters.
        q: joint angles [rad], (..., 2).
        qdot: joint velocities [rad/s], (..., 2).

    Returns:
        C matrix [N m s], (..., 2, 2) (Christoffel-symbol form).
    """
    _, q2 = pair(q)
    w1, w2 = pair(qdot)
    h = p.m2 * p.l1 * p.l2 * np.sin(q2)
    zero = np.zeros_like(h * w1)
    row1 = np.stack([-h * w2, -h * (w1 + w2)], -1)
    row2 = np.stack([h * w1, zero], -1)
    return np.stack([row1, row2], -2)


def gravity(p: ArmParams, q: ArrayLike) -> Array:
    """Gravity torques G(q), with θ measured from the upward vertical.

    Args:
        p: arm parameters.
        q: joint angles [rad], (..., 2).

    Returns:
        G [N m], (..., 2).
    """
    q1, q2 = pair(q)
    s1 = np.sin(q1)
    s12 = np.sin(q1 + q2)
    g2 = -p.m2 * p.g * p.l2 * s12
    g1 = -(p.m1 + p.m2) * p.g * p.l1 * s1 + g2
    return np.stack([g1, g2], -1)


def gravity_jacobian(p: ArmParams, q: ArrayLike) -> Array:
    """∂G/∂q, the gravity torques' Jacobian (the stiffness gravity adds about q).

    Args:
        p: arm parameters.
        q: joint angles [rad], (..., 2).

    Returns:
        ∂G_i/∂q_j [N m/rad], (..., 2, 2), symmetric.
    """
    q1, q2 = pair(q)
    c12 = -p.m2 * p.g * p.l2 * np.cos(q1 + q2)
    c11 = -(p.m1 + p.m2) * p.g * p.l1 * np.cos(q1) + c12
    return np.stack([np.stack([c11, c12], -1), np.stack([c12, c12], -1)], -2)


def inverse_dynamics(
    p: ArmParams,
    q: ArrayLike,
    qdot: ArrayLike,
    qddot: ArrayLike,
    variant: CoriolisVariant = "lagrangian",
) -> Array:
    """Torque τ = M(q) q̈ + C(q, q̇) + G(q) [N m], (..., 2)."""
    m = mass_matrix(p, q)
    acc = np.asarray(qddot, dtype=float)
    return (m @ acc[..., None])[..., 0] + coriolis(p, q, qdot, variant) + gravity(p, q)


def forward_dynamics(
    p: ArmParams,
    q: ArrayLike,
    qdot: ArrayLike,
    tau: ArrayLike,
    variant: CoriolisVariant = "lagrangian",
) -> Array:
    """Joint accelerations q̈ = M⁻¹ (τ - C - G) [rad/s^2], (..., 2)."""
    rhs = np.asarray(tau, dtype=float) - coriolis(p, q, qdot, variant) - gravity(p, q)
    acc = np.linalg.solve(mass_matrix(p, q), rhs[..., None])[..., 0]
    return np.asarray(acc, dtype=np.float64)


def energy(p: ArmParams, q: ArrayLike, qdot: ArrayLike) -> Array:
    """Total mechanical energy, kinetic plus potential (zero at the shoulder height) [J], (...)."""
    w = np.asarray(qdot, dtype=float)
    kinetic = 0.5 * np.einsum("...i,...ij,...j->...", w, mass_matrix(p, q), w)
    elbow, tip = forward((p.l1, p.l2), q)
    elbow_y, tip_y = elbow[..., 1], tip[..., 1]
    return kinetic + p.g * (p.m1 * elbow_y + p.m2 * tip_y)


def forward_kinematics(p: ArmParams, q: ArrayLike) -> tuple[Array, Array]:
    """Elbow and tip positions in the paper's plane (eq. 1): x horizontal, y up.

    Args:
        p: arm parameters.
        q: joint angles [rad], (..., 2).

    Returns:
        (elbow, tip), each [m], (..., 2) as (x, y). In MuJoCo's world frame this is (x, z).
    """
    return forward((p.l1, p.l2), q)


def float_constants(p: ArmParams) -> tuple[float, float, float, float, float]:
    """(a, b, d, g1, g2): M11 = a + 2 b cos q2, M12 = d + b cos q2, M22 = d; G from g1, g2."""
    a = (p.m1 + p.m2) * p.l1**2 + p.m2 * p.l2**2
    b = p.m2 * p.l1 * p.l2
    d4 = p.m2 * p.l2**2
    g1 = (p.m1 + p.m2) * p.g * p.l1
    g2 = p.m2 * p.g * p.l2
    return a, b, d4, g1, g2


def float_terms(p: ArmParams, variant: CoriolisVariant = "lagrangian") -> TermsFn:
    """The same M and C + G on plain floats, for controllers called once per physics step.

    Returns:
        (q1, q2, q̇1, q̇2) -> (M11, M12, M22 [kg m^2], bias1, bias2 [N m]), the bias being
        C(q, q̇) + G(q); a closure over the constants, about 0.3 µs a call.
    """
    if variant not in CORIOLIS_VARIANTS:
        raise ConfigError(f"coriolis variant = {variant!r}; valid: {CORIOLIS_VARIANTS}")
    a, b, d4, g1, g2 = float_constants(p)
    printed = variant == "printed"
    cos, sin = math.cos, math.sin

    def terms(
        q1: float, q2: float, w1: float, w2: float
    ) -> tuple[float, float, float, float, float]:
        bc = b * cos(q2)
        h = b * sin(q2)
        if printed:
            c_1 = -h * (2.0 * w1 * w2 + w1 * w1)
            c_2 = -h * w1 * w2
        else:
            c_1 = -h * (2.0 * w1 * w2 + w2 * w2)
            c_2 = h * w1 * w1
        g_2 = -g2 * sin(q1 + q2)
        return a + 2.0 * bc, d4 + bc, d4, c_1 - g1 * sin(q1) + g_2, c_2 + g_2

    return terms


def float_inverse_dynamics(
    p: ArmParams, variant: CoriolisVariant = "lagrangian"
) -> InverseDynamicsFn:
    """τ = M(q) v + C(q, q̇) + G(q) on plain floats, in one call (the hot path of the loop).

    The Lagrangian C is fused: the same floating-point operations, in the same order, as
    ``M v + bias`` over :func:`float_terms`, so both give bit-identical torques, and it saves
    two Python calls per physics step. The printed C (an ablation, off the hot path) is
    ``M v + bias`` over :func:`float_terms` itself.

    Returns:
        (q1, q2, q̇1, q̇2, v1, v2) -> (τ1, τ2) [N m], v being the joint accelerations [rad/s^2].
    """
    if variant not in CORIOLIS_VARIANTS:
        raise ConfigError(f"coriolis variant = {variant!r}; valid: {CORIOLIS_VARIANTS}")
    if variant == "printed":
        terms = float_terms(p, variant)

        def unfused(
            q1: float, q2: float, w1: float, w2: float, v1: float, v2: float
        ) -> tuple[float, float]:
            m11, m12, m22, b1, b2 = terms(q1, q2, w1, w2)
            return m11 * v1 + m12 * v2 + b1, m12 * v1 + m22 * v2 + b2

        return unfused
    a, b, d4, g1, g2 = float_constants(p)
    cos, sin = math.cos, math.sin

    def lagrangian(
        q1: float, q2: float, w1: float, w2: float, v1: float, v2: float
    ) -> tuple[float, float]:
        bc = b * cos(q2)
        h = b * sin(q2)
        g_2 = -g2 * sin(q1 + q2)
        m12 = d4 + bc
        return (
            (a + 2.0 * bc) * v1 + m12 * v2 + (-h * (2.0 * w1 * w2 + w2 * w2) - g1 * sin(q1) + g_2),
            m12 * v1 + d4 * v2 + (h * w1 * w1 + g_2),
        )

    return lagrangian

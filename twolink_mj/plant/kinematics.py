"""Closed-form kinematics of the arm in the paper's plane: tip from angles and angles from tip.

With θ = 0 up (the paper's eq. 1), the tip of links of lengths l1, l2 is

    x = l1 sin θ1 + l2 sin(θ1 + θ2),   y = l1 cos θ1 + l2 cos(θ1 + θ2).

The inverse has two branches (the elbow's two sides): with r² = x² + y²,

    cos θ2 = (r² - l1² - l2²) / (2 l1 l2),   θ2 = ±acos(cos θ2),
    θ1 = atan2(x, y) - atan2(l2 sin θ2, l1 + l2 cos θ2),

``elbow="positive"`` takes θ2 >= 0, ``"negative"`` θ2 <= 0. The reachable set is the annulus
|l1 - l2| <= r <= l1 + l2; on its two circles sin θ2 = 0 and the Jacobian

    J = [[l1 cos θ1 + l2 cos θ12, l2 cos θ12], [-l1 sin θ1 - l2 sin θ12, -l2 sin θ12]],

det J = -l1 l2 sin θ2, is singular. Rates and accelerations follow from p' = J θ' and
p'' = J θ'' + J' θ'. Every function works on batches (trailing axis 2).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twolink_mj.errors import ConfigError
from twolink_mj.plant.choices import ELBOWS as ELBOWS
from twolink_mj.plant.choices import Elbow as Elbow

Array = NDArray[np.float64]


def _split(x: ArrayLike) -> tuple[Array, Array]:
    a = np.asarray(x, dtype=float)
    if a.shape[-1:] != (2,):
        raise ConfigError(f"expected a trailing axis of 2; got shape {a.shape}")
    return a[..., 0], a[..., 1]


def tip(lengths: tuple[float, float], q: ArrayLike) -> Array:
    """Tip (x, y) [m], (..., 2), of angles q [rad], (..., 2), for links (l1, l2) [m]."""
    l1, l2 = lengths
    q1, q2 = _split(q)
    return np.stack(
        [l1 * np.sin(q1) + l2 * np.sin(q1 + q2), l1 * np.cos(q1) + l2 * np.cos(q1 + q2)], -1
    )


def jacobian(lengths: tuple[float, float], q: ArrayLike) -> Array:
    """∂p/∂θ [m/rad], (..., 2, 2): row i is tip coordinate i, column j joint j."""
    l1, l2 = lengths
    q1, q2 = _split(q)
    c1, s1 = np.cos(q1), np.sin(q1)
    c12, s12 = np.cos(q1 + q2), np.sin(q1 + q2)
    row_x = np.stack([l1 * c1 + l2 * c12, l2 * c12], -1)
    row_y = np.stack([-l1 * s1 - l2 * s12, -l2 * s12], -1)
    return np.stack([row_x, row_y], -2)


def inverse(lengths: tuple[float, float], p: ArrayLike, elbow: Elbow = "positive") -> Array:
    """Angles θ [rad], (..., 2), that put the tip at p [m], (..., 2), on one elbow branch.

    Raises:
        ConfigError: a point outside the annulus |l1 - l2| <= |p| <= l1 + l2 (naming it), or
            an unknown branch.
    """
    if elbow not in ELBOWS:
        raise ConfigError(f"elbow = {elbow!r}; valid: {ELBOWS}")
    l1, l2 = lengths
    x, y = _split(p)
    r2 = x * x + y * y
    c2 = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    # Round-off at the boundary circles puts |cos θ2| a few ulps above 1.
    bad = np.abs(c2) > 1.0 + 1e-12
    if np.any(bad):
        i = np.unravel_index(int(np.flatnonzero(bad)[0]), bad.shape)
        raise ConfigError(
            f"tip point ({float(x[i]):.6g}, {float(y[i]):.6g}) m is out of reach: |p| = "
            f"{float(np.sqrt(r2[i])):.6g} m, the arm reaches {abs(l1 - l2):g} <= |p| <= "
            f"{l1 + l2:g} m"
        )
    q2 = np.arccos(np.clip(c2, -1.0, 1.0))
    if elbow == "negative":
        q2 = -q2
    q1 = np.arctan2(x, y) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
    return np.stack([q1, q2], -1)


def joint_motion(
    lengths: tuple[float, float], q: ArrayLike, pdot: ArrayLike, pddot: ArrayLike
) -> tuple[Array, Array]:
    """Joint rates [rad/s] and accelerations [rad/s^2], (..., 2) each, of a tip motion.

    θ' = J⁻¹ p' and θ'' = J⁻¹ (p'' - J' θ') at angles q [rad] for tip velocity pdot [m/s] and
    acceleration pddot [m/s^2]; singular where sin θ2 = 0 (the result is then inf or NaN).
    """
    l1, l2 = lengths
    q1, q2 = _split(q)
    vx, vy = _split(pdot)
    ax, ay = _split(pddot)
    c1, s1 = np.cos(q1), np.sin(q1)
    c12, s12 = np.cos(q1 + q2), np.sin(q1 + q2)
    det = -l1 * l2 * np.sin(q2)
    with np.errstate(divide="ignore", invalid="ignore"):

        def solve(bx: Array, by: Array) -> tuple[Array, Array]:
            # [[a, b], [c, d]]⁻¹ = [[d, -b], [-c, a]] / det
            a, b = l1 * c1 + l2 * c12, l2 * c12
            c, d = -l1 * s1 - l2 * s12, -l2 * s12
            return (d * bx - b * by) / det, (-c * bx + a * by) / det

        w1, w2 = solve(vx, vy)
        w12 = w1 + w2
        # J' θ': the tip's acceleration at zero joint acceleration.
        cx = -l1 * s1 * w1 * w1 - l2 * s12 * w12 * w12
        cy = -l1 * c1 * w1 * w1 - l2 * c12 * w12 * w12
        a1, a2 = solve(ax - cx, ay - cy)
    return np.stack([w1, w2], -1), np.stack([a1, a2], -1)

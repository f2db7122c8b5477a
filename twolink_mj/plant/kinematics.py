"""Closed-form kinematics of the arm in the paper's plane: tip from angles and angles from tip.

The one forward kinematics (eq. 1, θ = 0 up): x = l1 sin θ1 + l2 sin(θ1 + θ2),
y = l1 cos θ1 + l2 cos(θ1 + θ2); :mod:`twolink_mj.plant.dynamics` uses it too. The inverse has
two elbow branches and reaches the annulus |l1 - l2| <= r <= l1 + l2, on whose circles the
Jacobian (det J = -l1 l2 sin θ2) is singular. Every function works on batches (trailing axis 2).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twolink_mj.errors import ConfigError
from twolink_mj.plant.choices import ELBOWS as ELBOWS
from twolink_mj.plant.choices import Elbow as Elbow

Array = NDArray[np.float64]


def pair(x: ArrayLike) -> tuple[Array, Array]:
    """The two components of ``x``'s trailing axis (joints, or a point's x and y), (...,) each.

    Raises:
        ConfigError: if the trailing axis is not of length 2.
    """
    a = np.asarray(x, dtype=float)
    if a.shape[-1:] != (2,):
        raise ConfigError(f"expected a trailing axis of 2; got shape {a.shape}")
    return a[..., 0], a[..., 1]


def forward(lengths: tuple[float, float], q: ArrayLike) -> tuple[Array, Array]:
    """Elbow and tip positions (x, y) [m], (..., 2) each, of angles q [rad], (..., 2).

    Args:
        lengths: the links (l1, l2) [m].
        q: joint angles [rad], (..., 2); θ = 0 points the arm up.

    Returns:
        (elbow, tip), x horizontal and y up; in MuJoCo's world frame this is (x, z).
    """
    l1, l2 = lengths
    q1, q2 = pair(q)
    elbow = np.stack([l1 * np.sin(q1), l1 * np.cos(q1)], -1)
    return elbow, elbow + l2 * np.stack([np.sin(q1 + q2), np.cos(q1 + q2)], -1)


def tip(lengths: tuple[float, float], q: ArrayLike) -> Array:
    """Tip (x, y) [m], (..., 2), of angles q [rad], (..., 2), for links (l1, l2) [m]."""
    return forward(lengths, q)[1]


def jacobian(lengths: tuple[float, float], q: ArrayLike) -> Array:
    """∂p/∂θ [m/rad], (..., 2, 2): row i is tip coordinate i, column j joint j."""
    l1, l2 = lengths
    q1, q2 = pair(q)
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
    x, y = pair(p)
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
    q1, q2 = pair(q)
    vx, vy = pair(pdot)
    ax, ay = pair(pddot)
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

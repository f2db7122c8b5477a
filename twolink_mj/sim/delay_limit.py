"""The largest delay the paper's loop tolerates, from the sampled loop's characteristic roots.

The loop with a delay of d control periods, under either hold, is carried over one period
exactly (``scipy.linalg.expm``), and d* is the largest d whose loop matrix has every eigenvalue
inside the unit circle. The derivation and the values are in ``docs/robustness.md`` ("How much
delay the design tolerates").
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from twolink_mj.control.design import JointDesign
from twolink_mj.errors import ConfigError
from twolink_mj.plant.dynamics import gravity_jacobian, mass_matrix
from twolink_mj.plant.params import ArmParams
from twolink_mj.validate import pair, positive, whole

Array = NDArray[np.float64]

DELAY_HOLDS: tuple[str, ...] = ("torque", "synthetic")
# The search stops here [control periods]: a loop stable beyond it is reported as that.
MAX_DELAY = 100_000


def period_map(
    params: ArmParams, q_target: Sequence[float], period: float, *, hold: str = "torque"
) -> tuple[Array, Array, Array]:
    """One control period of the linearised arm about θd, with its input held.

    Args:
        params: the arm (plant = model).
        q_target: θd [rad], (2,).
        period: control period T [s].
        hold: ``"torque"`` or ``"synthetic"`` (module docstring).

    Returns:
        (Φ, Γ, A_g): z_(k+1) = Φ z_k + Γ u for z = (x1, x2, ẋ1, ẋ2), (4, 4) and (4, 2), and
        A_g = M⁻¹ ∂G/∂θ at θd [1/s²], (2, 2) (zero under the synthetic hold).
    """
    if hold not in DELAY_HOLDS:
        raise ConfigError(f"hold = {hold!r}; valid: {DELAY_HOLDS}")
    period = positive("period", period)
    qd = np.asarray(pair("q_target", q_target), dtype=float)
    a_g = np.zeros((2, 2))
    if hold == "torque":
        a_g = np.asarray(
            np.linalg.solve(mass_matrix(params, qd), gravity_jacobian(params, qd)), dtype=float
        )
    big = np.zeros((6, 6))
    big[0:2, 2:4] = np.eye(2)
    big[2:4, 0:2] = -a_g
    big[2:4, 4:6] = np.eye(2)
    e = expm(big * period)
    return e[0:4, 0:4], e[0:4, 4:6], a_g


def loop_matrix(
    params: ArmParams,
    joints: tuple[JointDesign, JointDesign],
    q_target: Sequence[float],
    period: float,
    delay: int,
    *,
    hold: str = "torque",
) -> Array:
    """The sampled loop with its delay line, (4 + 2d, 4 + 2d).

    State (z_k, u_(k−1), …, u_(k−d)); u_k = F z_k with F = [−K1 + A_g, −K2] (K1, K2 the
    joints' k1, k2 on the diagonal) enters the line and u_(k−d) drives the arm.
    """
    d = whole("delay", delay, 0, of="periods")
    phi, gamma, a_g = period_map(params, q_target, period, hold=hold)
    gain = np.hstack(
        [-np.diag([joints[0].k1, joints[1].k1]) + a_g, -np.diag([joints[0].k2, joints[1].k2])]
    )
    if d == 0:
        return phi + gamma @ gain
    n = 4 + 2 * d
    a = np.zeros((n, n))
    a[0:4, 0:4] = phi
    a[0:4, n - 2 : n] = gamma  # u_(k−d), the oldest in the line
    a[4:6, 0:4] = gain  # u_k enters the line
    a[6:n, 4 : n - 2] = np.eye(2 * d - 2)
    return a


def spectral_radius(
    params: ArmParams,
    joints: tuple[JointDesign, JointDesign],
    q_target: Sequence[float],
    period: float,
    delay: int,
    *,
    hold: str = "torque",
) -> float:
    """Largest |eigenvalue| of :func:`loop_matrix`: < 1 decays, > 1 grows (per period)."""
    a = loop_matrix(params, joints, q_target, period, delay, hold=hold)
    return float(np.max(np.abs(np.linalg.eigvals(a))))


def continuous_delay_margin(design: JointDesign) -> float:
    """φ_m / ω_c [s] of the continuous loop (k2 s + k1) / s², the first guess of d* T."""
    wc = np.sqrt((design.k2**2 + np.sqrt(design.k2**4 + 4 * design.k1**2)) / 2)
    return float(np.arctan2(design.k2 * wc, design.k1) / wc)


def largest_stable_delay(
    params: ArmParams,
    joints: tuple[JointDesign, JointDesign],
    q_target: Sequence[float],
    period: float,
    *,
    hold: str = "torque",
) -> int:
    """d* [control periods]: the loop is stable for every delay 0..d*, unstable at d* + 1.

    Returns -1 if even d = 0 is unstable. The search starts from the continuous loops' delay
    margin less half a period for the hold, brackets d* by steps that double, then bisects;
    it assumes the stable delays are 0..d* (more delay only takes phase away), which the
    tests check at d* and d* + 1 against the roots.
    """
    period = positive("period", period)

    def stable(d: int) -> bool:
        return spectral_radius(params, joints, q_target, period, d, hold=hold) < 1.0

    if not stable(0):
        return -1
    margin = min(continuous_delay_margin(j) for j in joints)
    guess = int(min(MAX_DELAY, max(0, round(margin / period - 0.5))))
    step = 1
    if stable(guess):
        lo, hi = guess, guess + 1
        while stable(hi):
            if hi >= MAX_DELAY:
                return MAX_DELAY
            lo, hi, step = hi, min(MAX_DELAY, hi + step), 2 * step
    else:
        lo, hi = guess - 1, guess
        while not stable(lo):
            hi, lo, step = lo, max(0, lo - step), 2 * step
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo

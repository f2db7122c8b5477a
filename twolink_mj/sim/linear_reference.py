"""What an ideally linearized arm would do: two decoupled double integrators θ̈ = v.

Two references, both independent of MuJoCo:

* :func:`sampled_data_response`: the exact solution of the digital loop, v computed by eq. 15 at
  each control instant and held between them (the double integrator is integrated exactly).
* :func:`continuous_response`: the closed form of the continuous loop
  θ̈ = k3 θd - k1 θ - k2 θ̇, a second-order system with w0² = k1 and 2ζw0 = k2.

The digital loop differs from the continuous one by O(period): about 1e-3 rad at 1 ms.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from twolink_mj.control.design import JointDesign

Array = NDArray[np.float64]


def _orbit(a: Array, x0: Array, n: int) -> Array:
    """x0, A x0, ..., A^(n-1) x0 for a 2x2 matrix, by repeated doubling: (n, 2)."""
    out = np.empty((max(n, 1), 2))
    out[0] = x0
    m, am = 1, a.copy()
    while m < n:
        k = min(m, n - m)
        out[m : m + k] = out[:k] @ am.T
        m, am = m + k, am @ am
    return out[:n]


def sampled_data_response(
    joints: tuple[JointDesign, JointDesign],
    q_target: tuple[float, float],
    q0: tuple[float, float],
    qdot0: tuple[float, float],
    *,
    dt: float,
    n_steps: int,
    control_every: int = 1,
) -> tuple[Array, Array, Array]:
    """The digital one-step MPC loop on exact double integrators.

    Between control instants (period T = control_every x dt) v is held and the double
    integrator is integrated exactly; at the instants the state obeys z_{j+1} - z* =
    A (z_j - z*) with A = [[1 - k1 T²/2, T - k2 T²/2], [-k1 T, 1 - k2 T]], evaluated here by
    matrix powers rather than a Python loop (this runs after every simulation).

    Args:
        joints: design of each joint.
        q_target: θd [rad], (2,).
        q0: initial angles [rad], (2,).
        qdot0: initial rates [rad/s], (2,).
        dt: sample spacing of the output [s].
        n_steps: number of steps; the output has n_steps + 1 rows.
        control_every: the control is recomputed every this many steps and held between.

    Returns:
        (q [rad], qdot [rad/s], v [rad/s^2]), each (n_steps + 1, 2).
    """
    n = n_steps + 1
    period = control_every * dt
    n_instants = (n - 1) // control_every + 1
    k = np.arange(n)
    instant, offset = k // control_every, (k % control_every) * dt
    q, w, v = (np.empty((n, 2)) for _ in range(3))
    between = control_every > 1
    for j, d in enumerate(joints):
        rest = d.k3 * float(q_target[j]) / d.k1
        a = np.array(
            [
                [1.0 - 0.5 * d.k1 * period**2, period - 0.5 * d.k2 * period**2],
                [-d.k1 * period, 1.0 - d.k2 * period],
            ]
        )
        e = _orbit(a, np.array([float(q0[j]) - rest, float(qdot0[j])]), n_instants)
        qj, wj = e[:, 0] + rest, e[:, 1]
        vj = d.k3 * float(q_target[j]) - d.k1 * qj - d.k2 * wj
        if between:  # exact double-integrator motion between control instants
            qj, wj, vj = qj[instant], wj[instant], vj[instant]
            qj, wj = qj + offset * wj + 0.5 * offset**2 * vj, wj + offset * vj
        q[:, j], w[:, j], v[:, j] = qj, wj, vj
    return q, w, v


def linear_loop_of(
    joints: tuple[JointDesign, JointDesign],
    q_target: tuple[float, float],
    q0: tuple[float, float],
    qdot0: tuple[float, float],
    *,
    dt: float,
    n: int,
    control_every: int = 1,
) -> tuple[Array, Array]:
    """The ideal linear loop's angles [rad] and rates [rad/s] on a run's n rows, (n, 2) each.

    What the paper's controller would give on exact double integrators
    (:func:`sampled_data_response`), for comparing with a trajectory of n rows at spacing dt.
    """
    q, qdot, _ = sampled_data_response(
        joints, q_target, q0, qdot0, dt=dt, n_steps=max(n - 1, 0), control_every=control_every
    )
    return q[:n], qdot[:n]


def second_order_response(
    k1: float, k2: float, k3: float, target: float, q0: float, qdot0: float, t: Array
) -> tuple[Array, Array]:
    """Closed-form solution of θ̈ = k3 θd - k1 θ - k2 θ̇ for any damping.

    Args:
        k1: position gain [1/s^2], > 0.
        k2: velocity gain [1/s], > 0.
        k3: reference gain [1/s^2].
        target: θd [rad].
        q0: θ(0) [rad].
        qdot0: θ̇(0) [rad/s].
        t: times [s], (n,).

    Returns:
        (θ [rad], θ̇ [rad/s]), each (n,).
    """
    t = np.asarray(t, dtype=float)
    rest = k3 * target / k1
    e0 = q0 - rest
    a = 0.5 * k2
    mu = np.sqrt(complex(a * a - k1))
    mt = mu * t
    cosh = np.cosh(mt).real
    # sinh(μt)/μ and μ sinh(μt) are real for real or imaginary μ; the series covers μ -> 0.
    if abs(mu) > 1e-7 / max(float(np.max(np.abs(t), initial=1.0)), 1.0):
        sinh_over = (np.sinh(mt) / mu).real
        mu_sinh = (mu * np.sinh(mt)).real
    else:
        sinh_over = t * (1.0 + (mt * mt).real / 6.0)
        mu_sinh = (mt * mt).real / np.where(t == 0, 1.0, t)
    decay = np.exp(-a * t)
    b = qdot0 + a * e0
    e = decay * (e0 * cosh + b * sinh_over)
    edot = -a * e + decay * (e0 * mu_sinh + b * cosh)
    return rest + e, edot


def continuous_response(
    joints: tuple[JointDesign, JointDesign],
    q_target: tuple[float, float],
    q0: tuple[float, float],
    qdot0: tuple[float, float],
    t: Array,
) -> tuple[Array, Array]:
    """The continuous closed loop of each joint, in closed form.

    Returns:
        (q [rad], qdot [rad/s]), each (len(t), 2).
    """
    cols = [
        second_order_response(d.k1, d.k2, d.k3, q_target[j], q0[j], qdot0[j], t)
        for j, d in enumerate(joints)
    ]
    q = np.stack([c[0] for c in cols], -1)
    qdot = np.stack([c[1] for c in cols], -1)
    return q, qdot

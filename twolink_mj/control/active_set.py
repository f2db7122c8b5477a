"""The MPC's QP solved on a guessed active set, and the KKT check that accepts or refuses it.

Plain floats, for one or two rows held at a bound; any guess that fails the KKT conditions
returns None and the caller asks the solver. The closed form and why the check makes it the
QP's unique solution are in ``docs/controllers.md`` ("The QP on a guessed active set").
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
# (row, side): row index of A, side +1 for its upper bound, -1 for its lower.
ActiveSet = tuple[tuple[int, int], ...]
_max = np.maximum.reduce  # (without ndarray.max's Python-level wrapper)


def solve_on_active_set(
    a: Array,
    lo: Array,
    hi: Array,
    z0: Sequence[float],
    active: ActiveSet,
    *,
    spread_h_inv: Sequence[Sequence[float]],
    row_move: Sequence[int],
    primal_tol: float,
    frozen_mass: tuple[float, float, float] | None = None,
    stacked: Array | None = None,
) -> tuple[list[float], list[float]] | None:
    """The QP's solution and the multipliers of ``active`` if ``active`` is its active set.

    Args:
        a: constraint matrix A, (m, 2Nu); rows ``r < len(row_move)`` are torque rows.
        lo: lower bounds l, (m,).
        hi: upper bounds u, (m,).
        z0: the unconstrained minimizer -P⁻¹ q [rad/s^2], (2Nu,).
        active: the guess, one or two torque rows with their sides.
        spread_h_inv: ½ H⁻¹ of one joint, each entry twice (one per joint) along a row: row
            j is (½ H⁻¹[j, 0], ½ H⁻¹[j, 0], ½ H⁻¹[j, 1], ...), (Nu, 2Nu).
        row_move: the move each torque row acts on, (number of torque rows,).
        primal_tol: how far a row may lie past its bound [N m or rad/s].
        frozen_mass: (M11, M12, M22) [kg m^2] if A is I ⊗ M (the frozen box alone, no rate
            rows): the rows are then checked on floats, without a product with A.
        stacked: [[A, -u], [-A, l]], (2m, 2Nu + 1), if the caller has it (else built here).

    Returns:
        (z [rad/s^2], (2Nu,); the multipliers of ``active``'s rows in its order), or None if
        the guess does not meet the KKT conditions (or is not one or two torque rows).
    """
    n_torque = len(row_move)
    if len(active) == 1:
        ((r1, side1),) = active
        r2, side2 = r1, 0
    elif len(active) == 2:
        (r1, side1), (r2, side2) = active
    else:
        return None
    if r1 >= n_torque or r2 >= n_torque:
        return None
    j1, j2 = row_move[r1], row_move[r2]
    if frozen_mass is None:
        p1, q1 = a.item(r1, 2 * j1), a.item(r1, 2 * j1 + 1)
        p2, q2 = a.item(r2, 2 * j2), a.item(r2, 2 * j2 + 1)
        d1 = hi.item(r1) if side1 > 0 else lo.item(r1)
        d2 = hi.item(r2) if side2 > 0 else lo.item(r2)
    else:  # row 2k + i of A = I ⊗ M is row i of M at move k
        m11, m12, m22 = frozen_mass
        p1, q1 = (m12, m22) if r1 % 2 else (m11, m12)
        p2, q2 = (m12, m22) if r2 % 2 else (m11, m12)
        low, high = lo.tolist(), hi.tolist()
        d1 = high[r1] if side1 > 0 else low[r1]
        d2 = high[r2] if side2 > 0 else low[r2]
    h1, h2 = spread_h_inv[j1], spread_h_inv[j2]  # ½ H⁻¹ is symmetric: row j is column j
    s11 = h1[2 * j1] * (p1 * p1 + q1 * q1)
    e1 = p1 * z0[2 * j1] + q1 * z0[2 * j1 + 1] - d1  # A_W z0 - d_W
    if side2 == 0:
        if not s11 > 0.0:
            return None
        y1, y2, p2, q2 = e1 / s11, 0.0, 0.0, 0.0
        y = [y1]
    else:
        s22 = h2[2 * j2] * (p2 * p2 + q2 * q2)
        s12 = h1[2 * j2] * (p1 * p2 + q1 * q2)
        det = s11 * s22 - s12 * s12
        if not det > 1e-12 * s11 * s22:  # (nearly) dependent rows: leave them to the solver
            return None
        e2 = p2 * z0[2 * j2] + q2 * z0[2 * j2 + 1] - d2
        y1, y2 = (s22 * e1 - s12 * e2) / det, (s11 * e2 - s12 * e1) / det
        if not side2 * y2 > 0.0:
            return None
        y = [y1, y2]
    if not side1 * y1 > 0.0:
        return None
    # z = z0 - P⁻¹ A_Wᵀ y: (P⁻¹ a_r) at move k is ½ H⁻¹[k, j_r] (p_r, q_r).
    p1, q1, p2, q2 = y1 * p1, y1 * q1, y2 * p2, y2 * q2
    z: list[float] = []
    if frozen_mass is None:
        for i in range(0, len(h1), 2):
            g1, g2 = h1[i], h2[i]
            z += (z0[i] - g1 * p1 - g2 * p2, z0[i + 1] - g1 * q1 - g2 * q2)
        # Every row at once: [A -u; -A l] (z, 1) <= tol. A NaN makes the max NaN: refused.
        if stacked is None:
            stacked = np.block([[a, -hi[:, None]], [-a, lo[:, None]]])
        z.append(1.0)
        if not _max(stacked.dot(np.array(z))) <= primal_tol:
            return None
        return z[:-1], y
    # A = I ⊗ M: the rows of move k are M z_k, checked as z is built.
    for i in range(0, len(h1), 2):
        g1, g2 = h1[i], h2[i]
        u1 = z0[i] - g1 * p1 - g2 * p2
        u2 = z0[i + 1] - g1 * q1 - g2 * q2
        z += (u1, u2)
        v1, v2 = m11 * u1 + m12 * u2, m12 * u1 + m22 * u2
        if not (
            low[i] - primal_tol <= v1 <= high[i] + primal_tol
            and low[i + 1] - primal_tol <= v2 <= high[i + 1] + primal_tol
        ):
            return None
    return z, y

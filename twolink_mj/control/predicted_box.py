"""The torque box along the previous plan's prediction: M and b at N states, and a certificate.

:class:`PredictedBox` computes M_k and b_k at the N predicted states at once (one product with
a constant matrix, one ``cos`` and one ``sin`` over arrays);
:meth:`PredictedBox.certainly_inside` is a sufficient condition, on floats, that moves keep
every block inside the box. The derivation and the bounds are in ``docs/controllers.md``
("The predicted box and its certificate").
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from twolink_mj.control.mpc_problem import CondensedProblem
from twolink_mj.plant.dynamics import float_constants
from twolink_mj.plant.params import ArmParams

Array = NDArray[np.float64]
Terms = tuple[float, float, float, float, float]  # M11, M12, M22 [kg m^2], b1, b2 [N m]


class PredictedBox:
    """M and b of the arm at steps 0..N-1 of the previous plan's prediction.

    Attributes:
        horizon: N, the number of torque blocks.
    """

    def __init__(self, params: ArmParams, problem: CondensedProblem) -> None:
        spec = problem.spec
        n, nu = spec.horizon, spec.control_horizon
        self.horizon = n
        self._nu = nu
        self._step = spec.step
        self._consts = float_constants(params)
        a, b, d4, g1, g2 = self._consts
        ns = 4 + 2 * nu  # s = (q1, w1, q2, w2, z_0 .. z_{2Nu-1})
        # State rows of each joint j at steps k = 0..N-1: now, then prediction row k - 1.
        angle = np.zeros((2, n, ns))
        rate = np.zeros((2, n, ns))
        for j in range(2):
            angle[j, 0, 2 * j] = 1.0
            rate[j, 0, 2 * j + 1] = 1.0
            angle[j, 1:, 2 * j : 2 * j + 2] = problem.sx[0 : 2 * n - 2 : 2]
            rate[j, 1:, 2 * j : 2 * j + 2] = problem.sx[1 : 2 * n - 2 : 2]
            angle[j, 1:, 4 + j : 4 + 2 * nu : 2] = problem.su[0 : 2 * n - 2 : 2]
            rate[j, 1:, 4 + j : 4 + 2 * nu : 2] = problem.su[1 : 2 * n - 2 : 2]
        q1, q2 = angle
        w1, w2 = rate

        def interleave(x: Array, y: Array) -> Array:
            out = np.empty((2 * n, ns))
            out[0::2], out[1::2] = x, y
            return out

        # Rows of T s: q2 three times (cos: M11, M12 of row 0, M12 of row 1, block by block),
        # then (q2, q2) interleaved, q1, q1 + q2 (sin), then the Coriolis factors interleaved:
        # C1 = sin q2 (b w2) (-(2 w1 + w2)), C2 = sin q2 (b w1) w1.
        self._t = np.vstack(
            (
                q2,
                q2,
                q2,
                interleave(q2, q2),
                q1,
                q1 + q2,
                interleave(b * w2, b * w1),
                interleave(-(2.0 * w1 + w2), w1),
            )
        )
        self._m_coef = np.concatenate((np.full(n, 2.0 * b), np.full(2 * n, b)))
        self._m_base = np.concatenate((np.full(n, a), np.full(2 * n, d4)))
        # G of the interleaved rows from (sin q1, sin q12): row 2k -g1 s1 - g2 s12, 2k+1 -g2 s12.
        grav = np.zeros((2 * n, 2 * n))
        k = np.arange(n)
        grav[2 * k, k] = -g1
        grav[2 * k, n + k] = -g2
        grav[2 * k + 1, n + k] = -g2
        self._grav = grav
        self._s = np.zeros(ns)

    def mass_and_bias(
        self, q1: float, w1: float, q2: float, w2: float, plan: Sequence[float] | Array
    ) -> tuple[Array, Array]:
        """The entries (M11, M12 of row 0, M12 of row 1) and the bias of every block.

        Args:
            q1: joint 1's angle now [rad].
            w1: joint 1's rate now [rad/s].
            q2: joint 2's angle now [rad].
            w2: joint 2's rate now [rad/s].
            plan: the previous plan's moves, interleaved [rad/s^2], (2Nu,).

        Returns:
            ((M11_k.., M12_k.., M12_k..) [kg m^2], (3N,); (b1_0, b2_0, b1_1, ..) [N m], (2N,)).
        """
        n = self.horizon
        s = self._s
        s[0:4] = (q1, w1, q2, w2)
        s[4:] = plan
        y = self._t.dot(s)
        mass = np.cos(y[: 3 * n]) * self._m_coef + self._m_base
        sn = np.sin(y[3 * n : 7 * n])
        bias = sn[: 2 * n] * y[7 * n : 9 * n] * y[9 * n :] + self._grav.dot(sn[2 * n :])
        return mass, bias

    def certainly_inside(
        self,
        terms: Terms,
        z: Sequence[float],
        w1: float,
        w2: float,
        plan: Sequence[float] | Array,
        tau_max: tuple[float, float],
        shift: tuple[float, float] | None = None,
    ) -> bool:
        """Whether the moves z keep every block inside the box, by the bound above.

        True only if they do; False where the bound cannot tell (the rows must then be checked).

        Args:
            terms: M and b at the current state (step 0).
            z: the moves to check, interleaved [rad/s^2], (2Nu,).
            w1: joint 1's rate now [rad/s].
            w2: joint 2's rate now [rad/s].
            plan: the previous plan's moves, which predict the states [rad/s^2], (2Nu,).
            tau_max: the box (τmax1, τmax2) [N m].
            shift: d̂ of offset-free MPC [rad/s^2]: the rows bound M (u - d̂) + b.
        """
        nu, dt = self._nu, self._step
        _, b, _, g1, g2 = self._consts
        b, g1, g2 = abs(b), abs(g1), abs(g2)
        # Largest |rate| of each joint over steps 0..N-1 of the plan's prediction.
        top1, top2 = abs(w1), abs(w2)
        for i in range(nu - 1):
            w1 += dt * plan[2 * i]
            w2 += dt * plan[2 * i + 1]
            top1, top2 = max(top1, abs(w1)), max(top2, abs(w2))
        tail = (self.horizon - nu) * dt
        r1 = max(top1, abs(w1 + tail * plan[2 * nu - 2]))
        r2 = max(top2, abs(w2 + tail * plan[2 * nu - 1]))
        span = (self.horizon - 1) * dt
        dq1, dq2 = span * r1, span * r2
        dm11, dm12 = 2.0 * b * dq2, b * dq2
        db1 = g1 * dq1 + g2 * (dq1 + dq2) + 2.0 * b * r2 * (2.0 * r1 + r2)
        db2 = g2 * (dq1 + dq2) + 2.0 * b * r1 * r1
        m11, m12, m22, b1, b2 = terms
        t1, t2 = tau_max
        s1, s2 = (0.0, 0.0) if shift is None else shift
        for j in range(nu):
            u1, u2 = z[2 * j] - s1, z[2 * j + 1] - s2
            a1, a2 = abs(u1), abs(u2)
            # (Written so that a NaN anywhere answers False.)
            if not abs(m11 * u1 + m12 * u2 + b1) + dm11 * a1 + dm12 * a2 + db1 <= t1:
                return False
            if not abs(m12 * u1 + m22 * u2 + b2) + dm12 * a1 + db2 <= t2:
                return False
        return True

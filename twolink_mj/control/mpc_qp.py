"""The constrained multi-step MPC: a QP in the moves at every control instant, solved by OSQP.

The torque box |τi| <= τmax,i becomes linear in v through τ = M(q) v + b(q, q̇), b = C + G:

    -τmax - b(q, q̇) <= M(q) v <= τmax - b(q, q̇).

Over the horizon the (M, b) of each step are predicted one of two ways (``constraints``):

* ``"frozen"`` (default): M and b of the current state for every move. Exact at step 0, which is
  the move that is applied; the later rows only shape the plan.
* ``"predicted"``: M and b along the trajectory that the previous plan predicts from the current
  state (the double integrators driven by the last solution's moves), one pair of rows per
  prediction step k = 0..N-1. Step 0 is still exact.

Optional rate limits |θ̇i,k| <= θ̇max at k = 1..N are linear in the moves too; with them the QP
can be infeasible (a joint already faster than θ̇max, say), which is how the failure path is
exercised.

Why OSQP: it is maintained (osqp.org, the Stellato et al. ADMM solver), is installed with a
wheel on every platform, takes P, q, A, l, u directly, updates q, l, u and the values of A in
place without a new factorization of the pattern, warm-starts from the last solution by default,
detects primal infeasibility with a certificate, and polishes to the exact active set so that
the solution satisfies the KKT conditions to round-off. Its cost here is Python call overhead of
tens of µs; when the unconstrained optimum already satisfies every row (most of the time once
near the target) that optimum is the QP's solution and OSQP is not called (status
``"inactive"``).

Failure handling: any status other than solved (infeasible, max iterations, inaccurate, error)
is logged, and the torque then comes from the defined fallback: the unconstrained optimum's
first move, its torque clipped to the box (``fallback=True`` in the log).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Literal

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray

from twolink_mj import signals
from twolink_mj.control.boxed import BoxedController
from twolink_mj.control.mpc_problem import CondensedProblem, MPCSpec
from twolink_mj.errors import ConfigError
from twolink_mj.plant.dynamics import coriolis, gravity, mass_matrix
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.torque_box import TorqueLimits
from twolink_mj.validate import positive

Array = NDArray[np.float64]
ConstraintModel = Literal["frozen", "predicted"]
CONSTRAINT_MODELS: tuple[str, ...] = ("frozen", "predicted")

_STATUS = {
    osqp.SolverStatus.OSQP_SOLVED: "solved",
    osqp.SolverStatus.OSQP_SOLVED_INACCURATE: "solved_inaccurate",
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE: "infeasible",
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE: "infeasible",
    osqp.SolverStatus.OSQP_MAX_ITER_REACHED: "max_iter",
}


@dataclasses.dataclass(frozen=True)
class KKTResiduals:
    """How well a QP solution meets the KKT conditions (∞-norms).

    Attributes:
        stationarity: ‖P x + q + Aᵀ y‖.
        primal: largest violation of l <= A x <= u.
        complementarity: largest |y_i| times the distance of row i from the bound its sign
            picks (y_i > 0: upper, y_i < 0: lower).
        dual_sign: largest multiplier of the wrong sign for a bound that is infinite.
    """

    stationarity: float
    primal: float
    complementarity: float
    dual_sign: float


@dataclasses.dataclass(frozen=True)
class QPSolution:
    """One solved QP, min ½ xᵀ P x + qᵀ x s.t. l <= A x <= u, and what the solver said.

    Attributes:
        P: Hessian, (n, n), full (not triangular).
        q: linear term, (n,).
        A: constraint matrix, (m, n).
        l: lower bounds, (m,).
        u: upper bounds, (m,).
        x: primal solution [rad/s^2], (n,).
        y: multipliers, (m,): > 0 on active upper bounds, < 0 on active lower bounds.
        status: the controller's status for this solve.
        iterations: ADMM iterations.
    """

    P: Array
    q: Array
    A: Array
    l: Array  # noqa: E741 - the solver's own name for the lower bounds
    u: Array
    x: Array
    y: Array
    status: str
    iterations: int

    def kkt(self) -> KKTResiduals:
        """The KKT residuals of (x, y)."""
        ax = self.A @ self.x
        primal = float(np.max(np.maximum(0.0, np.maximum(ax - self.u, self.l - ax)), initial=0.0))
        station = float(np.max(np.abs(self.P @ self.x + self.q + self.A.T @ self.y)))
        upper_gap = np.where(np.isfinite(self.u), self.u - ax, 0.0)
        lower_gap = np.where(np.isfinite(self.l), ax - self.l, 0.0)
        comp = np.where(self.y > 0, self.y * upper_gap, -self.y * lower_gap)
        wrong = np.where(
            self.y > 0,
            np.where(np.isfinite(self.u), 0.0, self.y),
            np.where(np.isfinite(self.l), 0.0, -self.y),
        )
        return KKTResiduals(
            stationarity=station,
            primal=primal,
            complementarity=float(np.max(np.abs(comp), initial=0.0)),
            dual_sign=float(np.max(wrong, initial=0.0)),
        )


class ConstrainedMPC(BoxedController):
    """Multi-step MPC on the feedback-linearized arm with the torque box as QP constraints.

    Implements :class:`~twolink_mj.control.protocol.Controller` and ``Logged``.

    Attributes:
        params: the controller's nominal arm model.
        problem: the condensed problem (spec, prediction and cost matrices).
        q_target: desired joint angles θd [rad], (2,).
        limits: the torque box, or None for none.
        constraints: how the box is predicted over the horizon (``"frozen"``/``"predicted"``).
        qdot_max: rate limit over the horizon [rad/s], or None.
        log: the per-call log.
    """

    def __init__(
        self,
        params: ArmParams,
        spec: MPCSpec,
        q_target: tuple[float, float],
        *,
        tau_max: float | tuple[float, float] | TorqueLimits | None = None,
        constraints: ConstraintModel = "frozen",
        qdot_max: float | None = None,
        eps: float = 1e-7,
        max_iter: int = 4000,
    ) -> None:
        if constraints not in CONSTRAINT_MODELS:
            raise ConfigError(f"constraints = {constraints!r}; valid: {CONSTRAINT_MODELS}")
        if isinstance(max_iter, bool) or int(max_iter) != max_iter or max_iter < 1:
            raise ConfigError(f"max_iter = {max_iter!r} must be a whole number >= 1")
        super().__init__(params, q_target, tau_max)
        self.problem = CondensedProblem.build(spec)
        self.constraints: ConstraintModel = constraints
        self.qdot_max = None if qdot_max is None else positive("qdot_max", qdot_max)
        self.eps = positive("eps", eps)
        n, nu = spec.horizon, spec.control_horizon
        self._n_moves = 2 * nu
        self._n_tau = 0 if self.limits is None else 2 * (nu if constraints == "frozen" else n)
        self._n_rows = self._n_tau + (0 if self.qdot_max is None else 2 * n)
        self._last: tuple[Array, Array, Array, Array, Array, Array, str, int] | None = None
        self._plan = np.zeros(self._n_moves)
        self._solver: osqp.OSQP | None = None
        if self._n_rows:
            self._setup_rows()
            self._setup_solver(max_iter=int(max_iter))

    # -- constraint rows -------------------------------------------------------------------

    def _setup_rows(self) -> None:
        """Constant parts of A, the sparsity pattern, and where M's entries go."""
        n, nu = self.problem.spec.horizon, self.problem.spec.control_horizon
        a = np.zeros((self._n_rows, self._n_moves))
        pattern = np.zeros_like(a, dtype=bool)
        n_blocks = self._n_tau // 2
        # Torque block k acts on move min(k, Nu-1) of both joints.
        self._block_move = np.minimum(np.arange(n_blocks), nu - 1)
        rows, cols = [], []
        for k, mv in enumerate(self._block_move):
            for i in range(2):
                for j in range(2):
                    rows.append(2 * k + i)
                    cols.append(2 * mv + j)
        self._m_rows = np.asarray(rows, dtype=int)
        self._m_cols = np.asarray(cols, dtype=int)
        pattern[self._m_rows, self._m_cols] = True
        if self.qdot_max is not None:
            rate = self.problem.rate_rows()
            for j in range(2):
                block = slice(self._n_tau + j * n, self._n_tau + (j + 1) * n)
                a[block, j::2] = rate
                pattern[block, j::2] = rate != 0.0
            # θ̇_k = θ̇_0 + (moves): the free response of the rate is the current rate.
            self._rate_free = self.problem.sx[1::2]
        self._a = a
        self._pattern_t = pattern.T.copy()

    def _rows(
        self,
        q1: float,
        q2: float,
        w1: float,
        w2: float,
        xi1: Array,
        xi2: Array,
        shift: tuple[float, float] | None = None,
    ) -> tuple[Array, Array, Array, tuple[float, float, float, float, float]]:
        """(A, l, u) at the current state, and M, b there (moves u = v + shift, if given)."""
        terms = self._terms(q1, q2, w1, w2)
        m11, m12, m22, b1, b2 = terms
        a = self._a
        lo = np.empty(self._n_rows)
        hi = np.empty(self._n_rows)
        if self.limits is not None:
            t1, t2 = self.limits.tau_max
            n_blocks = self._n_tau // 2
            if self.constraints == "frozen":
                m = np.tile((m11, m12, m12, m22), n_blocks)
                bias = np.tile((b1, b2), n_blocks)
            else:
                m_k, bias = self._predicted_terms(xi1, xi2)
                m = m_k.reshape(-1)
                bias = bias.reshape(-1)
            if shift is not None:
                # Moves u = v + d̂: M v + b = M u + (b - M d̂).
                bias = bias - (m.reshape(-1, 2, 2) @ np.asarray(shift)).reshape(-1)
            a[self._m_rows, self._m_cols] = m
            tmax = np.tile((t1, t2), n_blocks)
            lo[: self._n_tau] = -tmax - bias
            hi[: self._n_tau] = tmax - bias
        if self.qdot_max is not None:
            free = np.concatenate((self._rate_free @ xi1, self._rate_free @ xi2))
            lo[self._n_tau :] = -self.qdot_max - free
            hi[self._n_tau :] = self.qdot_max - free
        return a, lo, hi, terms

    def _predicted_terms(self, xi1: Array, xi2: Array) -> tuple[Array, Array]:
        """M (N, 2, 2) and b (N, 2) at steps k = 0..N-1 of the previous plan's prediction."""
        p = self.problem
        x1 = p.predict(xi1, self._plan[0::2])
        x2 = p.predict(xi2, self._plan[1::2])
        d1, d2 = self.q_target
        q = np.empty((p.spec.horizon, 2))
        w = np.empty((p.spec.horizon, 2))
        q[0] = (xi1[0] + d1, xi2[0] + d2)
        w[0] = (xi1[1], xi2[1])
        q[1:, 0] = x1[:-1, 0] + d1
        q[1:, 1] = x2[:-1, 0] + d2
        w[1:, 0] = x1[:-1, 1]
        w[1:, 1] = x2[:-1, 1]
        return mass_matrix(self.params, q), coriolis(self.params, q, w) + gravity(self.params, q)

    def _setup_solver(self, *, max_iter: int) -> None:
        p_upper = sp.triu(sp.csc_matrix(self.problem.qp_hessian)).tocsc()
        # A placeholder with every structural entry nonzero fixes the pattern for updates.
        pattern = self._pattern_t.T
        a0 = np.where(pattern, np.where(self._a != 0.0, self._a, 1.0), 0.0)
        solver = osqp.OSQP()
        solver.setup(
            p_upper,
            np.zeros(self._n_moves),
            sp.csc_matrix(a0),
            -np.ones(self._n_rows),
            np.ones(self._n_rows),
            verbose=False,
            eps_abs=self.eps,
            eps_rel=self.eps,
            max_iter=max_iter,
            polishing=True,
            warm_starting=True,
        )
        self._solver = solver

    # -- the controller protocol -----------------------------------------------------------

    def _reset_state(self) -> None:
        """Forget the last plan and the warm start."""
        self._last = None
        self._plan = np.zeros(self._n_moves)
        if self._solver is not None:
            self._solver.warm_start(x=np.zeros(self._n_moves), y=np.zeros(self._n_rows))

    def control(
        self, t: float, q1: float, q2: float, w1: float, w2: float
    ) -> tuple[float, float, float, float]:
        """Torques [N m] and synthetic controls [rad/s^2] for the measured state."""
        return self._step(time.perf_counter(), q1, q2, w1, w2)

    def _step(
        self,
        start: float,
        q1: float,
        q2: float,
        w1: float,
        w2: float,
        shift: tuple[float, float] | None = None,
    ) -> tuple[float, float, float, float]:
        """One control call from the state (q [rad], q̇ [rad/s]), begun at ``start`` [s].

        ``shift`` is the hook of offset-free MPC (:mod:`twolink_mj.control.offset_free`): a
        disturbance estimate d̂ [rad/s^2], (2,), of θ̈ = v + d̂. The QP's moves are then
        u = v + d̂ (the prediction model and its cost are unchanged in u, whose steady state
        u = 0 is v = -d̂ at θ = θd), the box is M u + b - M d̂ within ±τmax, and v = u - d̂.
        None (the plain MPC) leaves every number as it was.
        """
        d1, d2 = self.q_target
        xi1 = np.array((q1 - d1, w1))
        xi2 = np.array((q2 - d2, w2))
        z_free = self.problem.unconstrained(xi1, xi2)
        status, iterations, fallback = "inactive", 0, False
        if not self._n_rows:
            z = z_free
            terms = self._terms(q1, q2, w1, w2)
        else:
            a, lo, hi, terms = self._rows(q1, q2, w1, w2, xi1, xi2, shift)
            az = a @ z_free
            if np.all(az <= hi) and np.all(az >= lo):
                z = z_free
                self._last = None
            else:
                z, status, iterations, fallback = self._solve(a, lo, hi, xi1, xi2, z_free)
        if np.all(np.isfinite(z)):
            self._plan = z
        m11, m12, m22, b1, b2 = terms
        v1, v2 = float(z[0]), float(z[1])
        if shift is not None:
            v1, v2 = v1 - shift[0], v2 - shift[1]
        tau1 = m11 * v1 + m12 * v2 + b1
        tau2 = m12 * v1 + m22 * v2 + b2
        return self.finish(
            start, terms, tau1, tau2, v1, v2, status, fallback=fallback, iterations=iterations
        )

    def _solve(
        self,
        a: Array,
        lo: Array,
        hi: Array,
        xi1: Array,
        xi2: Array,
        z_free: Array,
        *,
        gradient: Array | None = None,
    ) -> tuple[Array, str, int, bool]:
        """One OSQP solve; (moves, status, iterations, fallback used).

        ``gradient`` replaces the QP's linear term 2 G ξ (the tracking MPC's hook,
        :class:`~twolink_mj.control.tracking.PreviewMPC`); None keeps it.
        """
        solver = self._solver
        assert solver is not None
        q = self.problem.gradient(xi1, xi2) if gradient is None else gradient
        try:
            # OSQP refuses non-finite data (a NaN measurement, say) by raising.
            solver.update(q=q, l=lo, u=hi, Ax=a.T[self._pattern_t])
            result = solver.solve(raise_error=False)
            signals.check()  # OSQP's own SIGINT handler turns a Ctrl-C into a stopped solve
            status = _STATUS.get(result.info.status_val, "failed")
            iterations = int(result.info.iter)
            x = result.x
        except (ValueError, osqp.OSQPException):
            status, iterations, x = "failed", 0, None
        if status == "solved" and x is not None and np.all(np.isfinite(x)):
            self._last = (
                q,
                a.copy(),
                lo,
                hi,
                np.asarray(x).copy(),
                np.asarray(result.y).copy(),
                status,
                iterations,
            )
            return np.asarray(x, dtype=float), status, iterations, False
        if status == "solved":
            status = "failed"
        self._last = None
        # The next solve must not start from a diverged iterate.
        start = z_free if np.all(np.isfinite(z_free)) else np.zeros(self._n_moves)
        solver.warm_start(x=start, y=np.zeros(self._n_rows))
        return z_free, status, iterations, True

    def last_solution(self) -> QPSolution | None:
        """The last QP that OSQP solved (None if the last call needed no solve or failed)."""
        if self._last is None:
            return None
        q, a, lo, hi, x, y, status, iterations = self._last
        return QPSolution(
            P=self.problem.qp_hessian,
            q=q,
            A=a,
            l=lo,
            u=hi,
            x=x,
            y=y,
            status=status,
            iterations=iterations,
        )

"""The constrained multi-step MPC: a QP in the moves at every control instant, by DAQP or OSQP.

:class:`ConstrainedMPC` turns the torque box into rows linear in v (τ = M v + b), with M and b
frozen at the current state or predicted along the last plan (``constraints``), and optional
rate limits. The unconstrained optimum is used when it meets every row (status
``"inactive"``); a failed solve falls back to that optimum's first move, clipped. Why DAQP is
the default, and how OSQP compares, is in ``docs/controllers.md`` ("The constrained MPC").
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Literal

import daqp
import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray

from twolink_mj import signals
from twolink_mj.control.boxed import BoxedController
from twolink_mj.control.mpc_problem import CondensedProblem, MPCSpec
from twolink_mj.errors import ConfigError
from twolink_mj.plant.dynamics import float_terms
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.torque_box import TauMax
from twolink_mj.validate import positive, whole

Array = NDArray[np.float64]
Terms = tuple[float, float, float, float, float]  # M11, M12, M22 [kg m^2], b1, b2 [N m]
ConstraintModel = Literal["frozen", "predicted"]
CONSTRAINT_MODELS: tuple[str, ...] = ("frozen", "predicted")
QPSolverName = Literal["daqp", "osqp"]
QP_SOLVERS: tuple[str, ...] = ("daqp", "osqp")

_STATUS = {
    osqp.SolverStatus.OSQP_SOLVED: "solved",
    osqp.SolverStatus.OSQP_SOLVED_INACCURATE: "solved_inaccurate",
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE: "infeasible",
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE: "infeasible",
    osqp.SolverStatus.OSQP_MAX_ITER_REACHED: "max_iter",
}
# DAQP's exit flags (darnstrom.github.io/daqp/parameters): 1 optimal, -1 infeasible,
# -4 iteration limit; the others (cycling, unbounded, non-convex, ...) are failures.
_DAQP_STATUS = {1: "solved", -1: "infeasible", -4: "max_iter"}
# Columns of (M11, M12, M22, b1, b2) that give M row by row: M11, M12, M21 = M12, M22.
_MASS_ENTRIES = np.array([0, 1, 1, 2])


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
        iterations: solver iterations (ADMM for OSQP, active-set changes for DAQP).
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
        qp_solver: ``"daqp"`` (dense active set, the default) or ``"osqp"`` (ADMM, polished).
        eps: OSQP's absolute and relative tolerance (DAQP's primal tolerance is fixed, 1e-9).
        log: the per-call log.
    """

    def __init__(
        self,
        params: ArmParams,
        spec: MPCSpec,
        q_target: tuple[float, float],
        *,
        tau_max: TauMax = None,
        constraints: ConstraintModel = "frozen",
        qdot_max: float | None = None,
        qp_solver: QPSolverName = "daqp",
        eps: float = 1e-7,
        max_iter: int = 4000,
    ) -> None:
        if constraints not in CONSTRAINT_MODELS:
            raise ConfigError(f"constraints = {constraints!r}; valid: {CONSTRAINT_MODELS}")
        if qp_solver not in QP_SOLVERS:
            raise ConfigError(f"qp_solver = {qp_solver!r}; valid: {QP_SOLVERS}")
        whole("max_iter", max_iter)
        super().__init__(params, q_target, tau_max)
        self.problem = CondensedProblem.build(spec)
        self.constraints: ConstraintModel = constraints
        self.qp_solver: QPSolverName = qp_solver
        self.qdot_max = None if qdot_max is None else positive("qdot_max", qdot_max)
        self.eps = positive("eps", eps)
        n, nu = spec.horizon, spec.control_horizon
        self._n_moves = 2 * nu
        self._n_tau = 0 if self.limits is None else 2 * (nu if constraints == "frozen" else n)
        self._n_rows = self._n_tau + (0 if self.qdot_max is None else 2 * n)
        self._last: tuple[Array, Array, Array, Array, Array, Array, str, int] | None = None
        self._plan = np.zeros(self._n_moves)
        self._float_terms = float_terms(params)
        # z_free = -K4 (e1, w1, e2, w2): both joints' gains in one interleaved matrix.
        gain = self.problem.gain
        self._neg_gain4 = np.zeros((self._n_moves, 4))
        self._neg_gain4[0::2, 0:2] = -gain
        self._neg_gain4[1::2, 2:4] = -gain
        # The QP's linear term 2 G ξ_j, interleaved, likewise (CondensedProblem.gradient).
        self._cross4 = np.zeros((self._n_moves, 4))
        self._cross4[0::2, 0:2] = 2.0 * self.problem.cross
        self._cross4[1::2, 2:4] = 2.0 * self.problem.cross
        # With the torque box alone (no rate rows), the rows of block k bound the torque of
        # move min(k, Nu-1) by M_k and b_k (the current state's when frozen): the check of the
        # unconstrained optimum needs no matrices.
        self._float_check = self.limits is not None and self.qdot_max is None
        self._solver: osqp.OSQP | None = None
        self._daqp: daqp.Model | None = None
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
        # Buffers of the rows' per-call values: no allocation but the returned l and u.
        self._m_buf = np.empty((n_blocks, 4))
        self._bias_buf = np.empty((n_blocks, 2))
        tmax = (0.0, 0.0) if self.limits is None else self.limits.tau_max
        self._tmax_rows = np.tile(tmax, n_blocks)

    def _rows(
        self,
        q1: float,
        q2: float,
        w1: float,
        w2: float,
        xi1: Array,
        xi2: Array,
        shift: tuple[float, float] | None = None,
        terms: Terms | None = None,
        steps: list[Terms] | None = None,
    ) -> tuple[Array, Array, Array, Terms]:
        """(A, l, u) at the current state, and M, b there (moves u = v + shift, if given).

        ``terms`` (M and b at the state) and ``steps`` (:meth:`_predicted_steps`) if the
        caller has them already.
        """
        if terms is None:
            terms = self._terms(q1, q2, w1, w2)
        m11, m12, m22, b1, b2 = terms
        a = self._a
        lo = np.empty(self._n_rows)
        hi = np.empty(self._n_rows)
        if self.limits is not None:
            if self.constraints == "frozen":
                self._m_buf[:] = (m11, m12, m12, m22)
                self._bias_buf[:] = (b1, b2)
                m = self._m_buf.reshape(-1)
                bias = self._bias_buf.reshape(-1)
            else:
                m_k, bias = self._predicted_terms(xi1, xi2, steps)
                m = m_k.reshape(-1)
                bias = bias.reshape(-1)
            if shift is not None:
                # Moves u = v + d̂: M v + b = M u + (b - M d̂).
                bias = bias - (m.reshape(-1, 2, 2) @ np.asarray(shift)).reshape(-1)
            a[self._m_rows, self._m_cols] = m
            tmax = self._tmax_rows
            lo[: self._n_tau] = -tmax - bias
            hi[: self._n_tau] = tmax - bias
        if self.qdot_max is not None:
            free = np.concatenate((self._rate_free @ xi1, self._rate_free @ xi2))
            lo[self._n_tau :] = -self.qdot_max - free
            hi[self._n_tau :] = self.qdot_max - free
        return a, lo, hi, terms

    def _predicted_terms(
        self, xi1: Array, xi2: Array, steps: list[Terms] | None = None
    ) -> tuple[Array, Array]:
        """M (N, 2, 2) and b (N, 2) at steps k = 0..N-1 of the previous plan's prediction.

        ``steps`` are :meth:`_predicted_steps` if the caller has them already.
        """
        t = np.array(self._predicted_steps(xi1, xi2) if steps is None else steps)
        return t[:, _MASS_ENTRIES].reshape(-1, 2, 2), t[:, 3:5]

    def _predicted_steps(self, xi1: Array, xi2: Array) -> list[Terms]:
        """(M11, M12, M22, b1, b2) at steps k = 0..N-1 of the previous plan's prediction.

        On floats, step by step (:class:`~twolink_mj.control.linearization.ArmTerms`): for
        N = 20 states that is a few times faster than the batched dynamics' array calls.
        """
        p = self.problem
        x1 = p.predict(xi1, self._plan[0::2]).tolist()
        x2 = p.predict(xi2, self._plan[1::2]).tolist()
        d1, d2 = self.q_target
        terms = self._float_terms  # the closure itself: 21 calls a control call
        e1, w1 = xi1.tolist()
        e2, w2 = xi2.tolist()
        steps = [terms(e1 + d1, e2 + d2, w1, w2)]
        steps += [
            terms(a[0] + d1, b[0] + d2, a[1], b[1]) for a, b in zip(x1[:-1], x2[:-1], strict=True)
        ]
        return steps

    def _setup_solver(self, *, max_iter: int) -> None:
        if self.qp_solver == "daqp":
            model = daqp.Model()
            model.setup(
                self.problem.qp_hessian,
                np.zeros(self._n_moves),
                np.where(self._pattern_t.T, 1.0, 0.0),
                np.ones(self._n_rows),
                -np.ones(self._n_rows),
            )
            # P is positive definite (CondensedProblem.build checks): no proximal term, so the
            # solution is the exact one of its active set. A row counts as violated beyond
            # 1e-9 (N m or rad/s), where OSQP's polished solution would hold it active.
            model.settings = {"eps_prox": 0.0, "primal_tol": 1e-9, "iter_limit": max_iter}
            self._daqp = model
            return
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
        if self._daqp is not None:
            self._daqp.update(sense=np.zeros(self._n_rows, dtype=np.int32))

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
        e1, e2 = q1 - d1, q2 - d2
        x4 = np.array((e1, w1, e2, w2))
        z_free = self._neg_gain4 @ x4
        status, iterations, fallback = "inactive", 0, False
        if not self._n_rows:
            z = z_free
            terms = self._terms(q1, q2, w1, w2)
        else:
            terms = self._terms(q1, q2, w1, w2)
            xi1 = np.array((e1, w1))
            xi2 = np.array((e2, w2))
            steps = None
            if self._float_check and self.constraints == "predicted":
                steps = self._predicted_steps(xi1, xi2)
            if self._float_check and self._inside_box(steps or [terms], z_free, shift):
                z = z_free
                self._last = None
            else:
                a, lo, hi, terms = self._rows(q1, q2, w1, w2, xi1, xi2, shift, terms, steps)
                az = a @ z_free
                # (The float check has found a row violated already.)
                if not self._float_check and (az <= hi).all() and (az >= lo).all():
                    z = z_free
                    self._last = None
                else:
                    z, status, iterations, fallback = self._solve(
                        a, lo, hi, xi1, xi2, z_free, gradient=self._cross4 @ x4
                    )
        if np.isfinite(z).all():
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

    def _inside_box(self, steps: list[Terms], z: Array, shift: tuple[float, float] | None) -> bool:
        """Whether every move of z keeps the torque inside the box: the rows, on floats.

        ``steps`` holds M and b of each torque block ([the current state's] when frozen: one
        for all); block k bounds move min(k, Nu-1). The same comparisons as ``l <= A z <= u``
        of :meth:`_rows` (M_k z against ±τmax - b_k), without building A.
        """
        assert self.limits is not None
        t1, t2 = self.limits.tau_max
        moves = z.tolist()
        last = len(moves) - 2
        n_blocks = self._n_tau // 2
        for k in range(n_blocks):
            m11, m12, m22, b1, b2 = steps[k] if len(steps) > 1 else steps[0]
            if shift is not None:
                b1 = b1 - (m11 * shift[0] + m12 * shift[1])
                b2 = b2 - (m12 * shift[0] + m22 * shift[1])
            j = min(2 * k, last)
            u1, u2 = moves[j], moves[j + 1]
            r1 = m11 * u1 + m12 * u2
            r2 = m12 * u1 + m22 * u2
            if not (-t1 - b1 <= r1 <= t1 - b1 and -t2 - b2 <= r2 <= t2 - b2):
                return False
        return True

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
        """One QP solve; (moves, status, iterations, fallback used).

        ``gradient`` replaces the QP's linear term 2 G ξ (the tracking MPC's hook,
        :class:`~twolink_mj.control.tracking.PreviewMPC`); None keeps it.
        """
        q = self.problem.gradient(xi1, xi2) if gradient is None else gradient
        if self._daqp is not None:
            x, y, status, iterations = self._solve_daqp(self._daqp, a, lo, hi, q)
        else:
            x, y, status, iterations = self._solve_osqp(a, lo, hi, q)
        if status == "solved" and x is not None and y is not None and np.isfinite(x).all():
            self._last = (q, a.copy(), lo, hi, x, y, status, iterations)
            return x, status, iterations, False
        if status == "solved":
            status = "failed"
        self._last = None
        # The next solve must not start from a diverged iterate or a wrong active set.
        if self._daqp is not None:
            self._daqp.update(sense=np.zeros(self._n_rows, dtype=np.int32))
        else:
            assert self._solver is not None
            start = z_free if np.all(np.isfinite(z_free)) else np.zeros(self._n_moves)
            self._solver.warm_start(x=start, y=np.zeros(self._n_rows))
        return z_free, status, iterations, True

    @staticmethod
    def _solve_daqp(
        model: daqp.Model, a: Array, lo: Array, hi: Array, q: Array
    ) -> tuple[Array | None, Array | None, str, int]:
        """(x, y, status, iterations) of DAQP from its last active set."""
        # DAQP takes NaN without complaint. A comes from the same M(q) as the bounds' bias
        # b(q, q̇) (and the rate rows' bounds from the state), so a NaN or inf anywhere in
        # the data shows in these two products.
        if not math.isfinite(float(lo @ hi) + float(q @ q)):
            return None, None, "failed", 0
        model.update(f=q, A=a, bupper=hi, blower=lo)
        x, _, flag, info = model.solve()
        signals.check()  # a Ctrl-C that arrived during the native solve
        status = _DAQP_STATUS.get(int(flag), "failed")
        return (
            np.asarray(x, dtype=float),
            np.asarray(info["lam"], dtype=float),
            status,
            int(info["iterations"]),
        )

    def _solve_osqp(
        self, a: Array, lo: Array, hi: Array, q: Array
    ) -> tuple[Array | None, Array | None, str, int]:
        """(x, y, status, iterations) of OSQP, warm-started from its last solution."""
        solver = self._solver
        assert solver is not None
        try:
            # OSQP refuses non-finite data (a NaN measurement, say) by raising.
            solver.update(q=q, l=lo, u=hi, Ax=a.T[self._pattern_t])
            result = solver.solve(raise_error=False)
            signals.check()  # OSQP's own SIGINT handler turns a Ctrl-C into a stopped solve
            status = _STATUS.get(result.info.status_val, "failed")
            iterations = int(result.info.iter)
        except (ValueError, osqp.OSQPException):
            return None, None, "failed", 0
        x = None if result.x is None else np.asarray(result.x, dtype=float).copy()
        y = None if result.y is None else np.asarray(result.y, dtype=float).copy()
        return x, y, status, iterations

    def last_solution(self) -> QPSolution | None:
        """The last QP that the solver solved (None if the last call needed no solve or failed)."""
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

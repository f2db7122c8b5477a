"""The constrained multi-step MPC: a QP in the moves at every control instant, by DAQP or OSQP.

:class:`ConstrainedMPC` turns the torque box into rows linear in v (τ = M v + b), with M and b
frozen at the current state or predicted along the last plan (``constraints``), and optional
rate limits. The unconstrained optimum is used when it meets every row (status
``"inactive"``); a failed solve falls back to that optimum's first move, clipped. Why DAQP is
the default, and how OSQP compares, is in ``docs/controllers.md`` ("The constrained MPC").
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from typing import Literal

import daqp
import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray

from twolink_mj import signals
from twolink_mj.control.active_set import ActiveSet, solve_on_active_set
from twolink_mj.control.boxed import BoxedController
from twolink_mj.control.choices import QP_SOLVERS as QP_SOLVERS
from twolink_mj.control.choices import QPSolverName as QPSolverName
from twolink_mj.control.mpc_problem import CondensedProblem, MPCSpec
from twolink_mj.control.predicted_box import PredictedBox
from twolink_mj.errors import ConfigError
from twolink_mj.plant.dynamics import float_terms
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.torque_box import TauMax
from twolink_mj.validate import positive, whole

Array = NDArray[np.float64]
Terms = tuple[float, float, float, float, float]  # M11, M12, M22 [kg m^2], b1, b2 [N m]
ConstraintModel = Literal["frozen", "predicted"]
CONSTRAINT_MODELS: tuple[str, ...] = ("frozen", "predicted")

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
# A row counts as violated beyond this [N m or rad/s], by DAQP and by the active-set guess.
_PRIMAL_TOL = 1e-9
Duals = tuple[tuple[int, ...], list[float]]  # the rows with a nonzero multiplier, and theirs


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

    Most of a call is on floats, so that its median is about a bare ``mj_step``'s
    (``scripts/bench_controllers.py``): the unconstrained optimum comes from the gain, the
    frozen box is checked on floats (the predicted one first by
    :meth:`~twolink_mj.control.predicted_box.PredictedBox.certainly_inside`), and with DAQP the
    previous call's active set is tried first
    (:func:`~twolink_mj.control.active_set.solve_on_active_set`: accepted only if it meets the
    KKT conditions, so the solution is the QP's exact one); DAQP runs when that guess fails,
    about one solve in a hundred on the paper's maneuver.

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
        self._last: _Last | None = None
        self._plan: list[float] | Array = [0.0] * self._n_moves  # (a subclass keeps an array)
        self._active: ActiveSet = ()
        self._active_rows: tuple[int, ...] = ()
        self._frozen_mass: tuple[float, float, float] | None = None  # A = I ⊗ M: its M
        self._float_terms = float_terms(params)
        # z_free = -K ξ_j per joint, move by move: (k_e, k_w) of each move.
        self._gains = [(float(ke), float(kw)) for ke, kw in self.problem.gain]
        self._spread_h_inv = np.repeat(0.5 * np.linalg.inv(self.problem.hessian), 2, 1).tolist()
        # The QP's linear term 2 G ξ_j, interleaved (CondensedProblem.gradient).
        self._cross4 = np.zeros((self._n_moves, 4))
        self._cross4[0::2, 0:2] = 2.0 * self.problem.cross
        self._cross4[1::2, 2:4] = 2.0 * self.problem.cross
        # With the torque box alone (no rate rows), the unconstrained optimum is checked
        # without building the rows: on floats when frozen, by a certificate when predicted.
        self._float_check = self.limits is not None and self.qdot_max is None
        self._box = PredictedBox(params, self.problem)
        self._solver: osqp.OSQP | None = None
        self._daqp: daqp.Model | None = None
        if self._n_rows:
            self._setup_rows()
            self._setup_solver(max_iter=int(max_iter))

    # -- constraint rows -------------------------------------------------------------------

    def _setup_rows(self) -> None:
        """Constant parts of A, the sparsity pattern, and where M's entries go."""
        n, nu = self.problem.spec.horizon, self.problem.spec.control_horizon
        nm = self._n_moves
        # A is a block of [[A, -u], [-A, l]], the rows of the active-set guess's check.
        self._stacked = np.zeros((2 * self._n_rows, nm + 1))
        a = np.zeros((self._n_rows, nm))
        pattern = np.zeros_like(a, dtype=bool)
        n_blocks = self._n_tau // 2
        # Torque block k acts on move min(k, Nu-1) of both joints; M22 is a constant.
        block_move = np.minimum(np.arange(n_blocks), nu - 1)
        self._row_move = np.repeat(block_move, 2).tolist()
        k, col = 2 * np.arange(n_blocks), 2 * block_move
        # Flat indices of (M11 of every block, M12 of row 0, M12 of row 1), PredictedBox's order.
        self._m_idx = np.concatenate((k * nm + col, k * nm + col + 1, (k + 1) * nm + col))
        a.reshape(-1)[(k + 1) * nm + col + 1] = self._float_terms(0.0, 0.0, 0.0, 0.0)[2]
        pattern.reshape(-1)[self._m_idx] = True
        pattern.reshape(-1)[(k + 1) * nm + col + 1] = True
        if self.qdot_max is not None:
            rate = self.problem.rate_rows()
            for j in range(2):
                block = slice(self._n_tau + j * n, self._n_tau + (j + 1) * n)
                a[block, j::2] = rate
                pattern[block, j::2] = rate != 0.0
            # θ̇_k = θ̇_0 + (moves): the free response of the rate is the current rate.
            self._rate_free = self.problem.sx[1::2]
        self._a = a
        self._a_flat = a.reshape(-1)
        self._pattern_t = pattern.T.copy()
        self._m_vals = np.empty(3 * n_blocks)
        tmax = (0.0, 0.0) if self.limits is None else self.limits.tau_max
        self._tmax_rows = np.tile(tmax, n_blocks)
        self._shift_cols = np.zeros(nm)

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
    ) -> tuple[Array, Array, Array, Terms]:
        """(A, l, u) at the current state, and M, b there (moves u = v + shift, if given).

        ``terms`` (M and b at the state) if the caller has them already. A is a buffer that
        the next call overwrites; l and u are new arrays.
        """
        if terms is None:
            terms = self._float_terms(q1, q2, w1, w2)
        a = self._a
        lo = np.empty(self._n_rows)
        hi = np.empty(self._n_rows)
        if self.limits is not None:
            nt = self._n_tau
            if self.constraints == "frozen":
                m11, m12, _, b1, b2 = terms
                nb = nt // 2
                m = self._m_vals
                m[:nb] = m11
                m[nb:] = m12
                bias = np.array((b1, b2) * nb)
                if self._float_check:
                    self._frozen_mass = (m11, m12, terms[2])
            else:
                m, bias = self._box.mass_and_bias(q1, w1, q2, w2, self._plan)
            self._a_flat[self._m_idx] = m
            if shift is not None:
                # Moves u = v + d̂: M v + b = M u + (b - M d̂).
                self._shift_cols[0::2] = shift[0]
                self._shift_cols[1::2] = shift[1]
                bias = bias - a[:nt].dot(self._shift_cols)
            np.subtract(-self._tmax_rows, bias, out=lo[:nt])
            np.subtract(self._tmax_rows, bias, out=hi[:nt])
        if self.qdot_max is not None:
            free = np.concatenate((self._rate_free @ xi1, self._rate_free @ xi2))
            lo[self._n_tau :] = -self.qdot_max - free
            hi[self._n_tau :] = self.qdot_max - free
        if self._frozen_mass is None:
            rows, st = self._n_rows, self._stacked
            st[:rows, :-1] = a
            np.negative(a, out=st[rows:, :-1])
            np.negative(hi, out=st[:rows, -1])
            st[rows:, -1] = lo
        return a, lo, hi, terms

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
            model.settings = {"eps_prox": 0.0, "primal_tol": _PRIMAL_TOL, "iter_limit": max_iter}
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
        self._plan = [0.0] * self._n_moves
        self._active = ()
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
        terms = self._float_terms(q1, q2, w1, w2)
        z = [-(ke * e + kw * w) for ke, kw in self._gains for e, w in ((e1, w1), (e2, w2))]
        status, iterations, fallback = "inactive", 0, False
        self._last = None
        if self._n_rows and not self._free_inside(terms, z, w1, w2, shift):
            xi1 = np.array((e1, w1))
            xi2 = np.array((e2, w2))
            a, lo, hi, terms = self._rows(q1, q2, w1, w2, xi1, xi2, shift, terms)
            # (The float check of a frozen box is exact: a row is violated.)
            if self._frozen_mass is not None or not self._inside(z):
                q = functools.partial(self.problem.gradient, xi1, xi2)
                z, status, iterations, fallback = self._solve_moves(a, lo, hi, z, q)
        if math.isfinite(sum(z)):
            self._plan = z
        m11, m12, m22, b1, b2 = terms
        v1, v2 = z[0], z[1]
        if shift is not None:
            v1, v2 = v1 - shift[0], v2 - shift[1]
        tau1 = m11 * v1 + m12 * v2 + b1
        tau2 = m12 * v1 + m22 * v2 + b2
        return self.finish(
            start, terms, tau1, tau2, v1, v2, status, fallback=fallback, iterations=iterations
        )

    def _free_inside(
        self,
        terms: Terms,
        z: list[float],
        w1: float,
        w2: float,
        shift: tuple[float, float] | None,
    ) -> bool:
        """Whether z surely keeps the torque in the box, without building the rows.

        Frozen: every block's rows, on floats (exact: False means a row is violated).
        Predicted: :meth:`PredictedBox.certainly_inside` (False: it cannot tell).
        With rate rows: False (the rows decide).
        """
        if not self._float_check:
            return False
        assert self.limits is not None
        if self.constraints == "predicted":
            return self._box.certainly_inside(
                terms, z, w1, w2, self._plan, self.limits.tau_max, shift
            )
        t1, t2 = self.limits.tau_max
        m11, m12, m22, b1, b2 = terms
        if shift is not None:
            b1 = b1 - (m11 * shift[0] + m12 * shift[1])
            b2 = b2 - (m12 * shift[0] + m22 * shift[1])
        for j in range(0, self._n_moves, 2):
            u1, u2 = z[j], z[j + 1]
            r1 = m11 * u1 + m12 * u2
            r2 = m12 * u1 + m22 * u2
            if not (-t1 - b1 <= r1 <= t1 - b1 and -t2 - b2 <= r2 <= t2 - b2):
                return False
        return True

    def _inside(self, z: list[float]) -> bool:
        """Whether l <= A z <= u for the rows last built: [A, -u; -A, l] (z, 1) <= 0."""
        return bool(np.maximum.reduce(self._stacked.dot(np.array([*z, 1.0]))) <= 0.0)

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
        """One QP solve; (moves [rad/s^2], (2Nu,), status, iterations, fallback used).

        ``gradient`` replaces the QP's linear term 2 G ξ (the tracking MPC's hook,
        :class:`~twolink_mj.control.tracking.PreviewMPC`); None keeps it.
        """

        def linear_term() -> Array:
            return self.problem.gradient(xi1, xi2) if gradient is None else gradient

        x, status, iterations, fallback = self._solve_moves(a, lo, hi, z_free.tolist(), linear_term)
        return np.array(x), status, iterations, fallback

    def _solve_moves(
        self,
        a: Array,
        lo: Array,
        hi: Array,
        free: list[float],
        linear_term: Callable[[], Array],
    ) -> tuple[list[float], str, int, bool]:
        """:meth:`_solve` on floats, the QP's linear term q computed only if needed."""
        x, duals, status, iterations = self._solve_qp(a, lo, hi, free, linear_term)
        if status == "solved" and x is not None and math.isfinite(sum(x)):
            self._last = _Last(linear_term, a.copy(), lo, hi, x, duals, status, iterations)
            return x, status, iterations, False
        if status == "solved":
            status = "failed"
        self._last = None
        self._active = ()
        # The next solve must not start from a diverged iterate or a wrong active set.
        if self._daqp is not None:
            self._daqp.update(sense=np.zeros(self._n_rows, dtype=np.int32))
        else:
            assert self._solver is not None
            start = np.array(free) if math.isfinite(sum(free)) else np.zeros(self._n_moves)
            self._solver.warm_start(x=start, y=np.zeros(self._n_rows))
        return free, status, iterations, True

    def _solve_qp(
        self,
        a: Array,
        lo: Array,
        hi: Array,
        z_free: list[float],
        linear_term: Callable[[], Array],
    ) -> tuple[list[float] | None, Duals, str, int]:
        """(x, nonzero multipliers, status, iterations) of the QP: the solver's own call.

        DAQP: the previous active set first, accepted by its KKT conditions
        (:func:`~twolink_mj.control.active_set.solve_on_active_set`, 0 iterations), then DAQP.
        OSQP: OSQP, warm-started (no guess: it stays the reference it is tested as).
        """
        if self._daqp is not None and self._active:
            guess = solve_on_active_set(
                a,
                lo,
                hi,
                z_free,
                self._active,
                spread_h_inv=self._spread_h_inv,
                row_move=self._row_move,
                primal_tol=_PRIMAL_TOL,
                frozen_mass=self._frozen_mass,
                stacked=None if self._frozen_mass is not None else self._stacked,
            )
            if guess is not None:
                x, y = guess
                return x, (self._active_rows, y), "solved", 0
        self._active = ()
        q = linear_term()
        # DAQP takes NaN without complaint, and OSQP's factorization keeps a NaN of A. A comes
        # from the same M(q) as the bounds' bias b(q, q̇) (and the rate rows' bounds from the
        # state), so a NaN or inf anywhere in the data shows in these two products. (The
        # guess refuses NaN itself.)
        if not math.isfinite(float(lo @ hi) + float(q @ q)):
            return None, ((), []), "failed", 0
        if self._daqp is None:
            return self._solve_osqp(a, lo, hi, q)
        x_arr, y_arr, status, iterations = self._solve_daqp(self._daqp, a, lo, hi, q)
        if status != "solved":
            return None, ((), []), status, iterations
        rows = tuple(np.flatnonzero(y_arr).tolist())
        values = y_arr[list(rows)].tolist()
        sides = [1 if y_r > 0.0 else -1 for y_r in values]
        self._active = tuple(zip(rows, sides, strict=True))
        self._active_rows = rows
        return x_arr.tolist(), (rows, values), status, iterations

    @staticmethod
    def _solve_daqp(
        model: daqp.Model, a: Array, lo: Array, hi: Array, q: Array
    ) -> tuple[Array, Array, str, int]:
        """(x, y, status, iterations) of DAQP from its last active set; finite data only."""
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
    ) -> tuple[list[float] | None, Duals, str, int]:
        """(x, nonzero multipliers, status, iterations) of OSQP, warm-started."""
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
            return None, ((), []), "failed", 0
        if result.x is None or result.y is None:
            return None, ((), []), status, iterations
        y = np.asarray(result.y, dtype=float)
        rows = tuple(np.flatnonzero(y).tolist())
        duals = (rows, y[list(rows)].tolist())
        return np.asarray(result.x, dtype=float).tolist(), duals, status, iterations

    def last_solution(self) -> QPSolution | None:
        """The last QP that the solver solved (None if the last call needed no solve or failed)."""
        last = self._last
        if last is None:
            return None
        y = np.zeros(self._n_rows)
        rows, values = last.duals
        y[list(rows)] = values
        return QPSolution(
            P=self.problem.qp_hessian,
            q=np.array(last.linear_term(), dtype=float),
            A=last.a,
            l=last.lo,
            u=last.hi,
            x=np.array(last.x),
            y=y,
            status=last.status,
            iterations=last.iterations,
        )


@dataclasses.dataclass(frozen=True)
class _Last:
    """What :meth:`ConstrainedMPC.last_solution` rebuilds its :class:`QPSolution` from."""

    linear_term: Callable[[], Array]
    a: Array
    lo: Array
    hi: Array
    x: list[float]
    duals: Duals
    status: str
    iterations: int

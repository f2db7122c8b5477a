"""Nonlinear MPC on the full arm dynamics with the torque box, by CasADi and FATROP (or IPOPT, SQP).

Multiple shooting over N intervals with RK4 substeps, the torque box as variable bounds, and the
linear MPC's cost with the torque weighted about G(θd). It runs at its own period
(``NMPCSpec.period``), falls back to the last iterate's first torque (clipped) when a solve
fails, and a Ctrl-C during a call always ends as ``KeyboardInterrupt``. The cost, the choice of
solvers and their measured speeds are in ``docs/controllers.md`` ("The nonlinear MPC").
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from twolink_mj import signals
from twolink_mj.control.boxed import BoxedController
from twolink_mj.control.buffered import BufferedNLP
from twolink_mj.control.choices import NMPC_DEFAULTS
from twolink_mj.control.choices import NMPC_SOLVERS as NMPC_SOLVERS
from twolink_mj.control.choices import NMPCSolver as NMPCSolver
from twolink_mj.control.compiled import library, nlp_functions
from twolink_mj.control.saturation import AT_LIMIT_TOL
from twolink_mj.errors import ConfigError
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.torque_box import TauMax
from twolink_mj.validate import non_negative, positive, whole

# Gains of the first call's guess (``_initial_guess``) [N m/rad], [N m s/rad].
_GUESS_KP, _GUESS_KD = 30.0, 10.0

_STATUS = {
    "Solve_Succeeded": "solved",
    "Solved_To_Acceptable_Level": "solved_inaccurate",
    "Infeasible_Problem_Detected": "infeasible",
    "Maximum_Iterations_Exceeded": "max_iter",
    "Maximum_CpuTime_Exceeded": "max_iter",
}


@dataclasses.dataclass(frozen=True)
class NMPCSpec:
    """Horizon, weights and solver settings of the nonlinear MPC.

    Attributes:
        horizon: shooting intervals N, >= 1.
        step: interval length δ [s], > 0.
        period: control period [s]: how often a solve is made, the torque held in between.
        substeps: RK4 steps per interval, >= 1.
        q_e: weight of ‖θ - θd‖² at intervals 1..N-1 [1/rad^2].
        q_d: weight of ‖θ̇‖² at intervals 1..N-1 [s^2/rad^2].
        p_e: weight of ‖θ_N - θd‖² [1/rad^2].
        p_d: weight of ‖θ̇_N‖² [s^2/rad^2].
        r: weight of ‖τ - G(θd)‖² for each interval [1/(N m)^2].
        max_iter: iteration limit per solve.
        tol: convergence tolerance (IPOPT's and FATROP's tol; SQP's primal and dual
            tolerances).
        solver: ``"fatrop"`` (interior point with a stage-wise Riccati factorization, the
            default), ``"ipopt"`` (interior point, general sparse) or ``"sqp"`` (CasADi
            sqpmethod with qrqp).
    """

    horizon: int = NMPC_DEFAULTS.horizon
    step: float = NMPC_DEFAULTS.step
    period: float = NMPC_DEFAULTS.period
    substeps: int = 2
    q_e: float = 1.0
    q_d: float = 0.02
    p_e: float = 1.0
    p_d: float = 0.02
    r: float = 1e-5
    max_iter: int = 100
    tol: float = 1e-6
    solver: NMPCSolver = NMPC_DEFAULTS.solver

    def __post_init__(self) -> None:
        if self.solver not in NMPC_SOLVERS:
            raise ConfigError(f"NMPC solver = {self.solver!r}; valid: {NMPC_SOLVERS}")
        for name in ("horizon", "substeps", "max_iter"):
            object.__setattr__(self, name, whole(f"NMPC {name}", getattr(self, name)))
        for name in ("step", "period", "tol"):
            positive(f"NMPC {name}", getattr(self, name))
        for name in ("q_e", "q_d", "p_e", "p_d", "r"):
            non_negative(f"NMPC weight {name}", getattr(self, name))

    def control_every(self, timestep: float) -> int:
        """Physics steps per control period for a plant of the given timestep [s].

        Raises:
            ConfigError: if the period is not a whole number of timesteps.
        """
        ratio = self.period / positive("timestep", timestep)
        every = round(ratio)
        if every < 1 or abs(ratio - every) > 1e-9 * max(1.0, ratio):
            raise ConfigError(
                f"NMPC period {self.period:g} s must be a whole multiple of the timestep "
                f"{timestep:g} s"
            )
        return int(every)

    def as_dict(self) -> dict[str, float | int]:
        """All fields, for manifests and tables."""
        return dataclasses.asdict(self)


def gravity_expr(params: ArmParams, q: ca.SX) -> ca.SX:
    """G(θ) [N m] as a CasADi expression; q = (θ1, θ2), (2,)."""
    p = params
    g2 = -p.m2 * p.g * p.l2 * ca.sin(q[0] + q[1])
    g1 = -(p.m1 + p.m2) * p.g * p.l1 * ca.sin(q[0]) + g2
    return ca.vertcat(g1, g2)


def forward_dynamics_expr(params: ArmParams, x: ca.SX, tau: ca.SX) -> ca.SX:
    """ẋ = (θ̇, M⁻¹ (τ - C - G)) as a CasADi expression; x = (θ1, θ2, θ̇1, θ̇2), (4,)."""
    q2, w1, w2 = x[1], x[2], x[3]
    p = params
    b = p.m2 * p.l1 * p.l2
    d4 = p.m2 * p.l2**2
    c2 = ca.cos(q2)
    m11 = (p.m1 + p.m2) * p.l1**2 + d4 + 2 * b * c2
    m12 = d4 + b * c2
    h = b * ca.sin(q2)
    g = gravity_expr(params, x[0:2])
    g1, g2 = g[0], g[1]
    r1 = tau[0] - (-h * (2 * w1 * w2 + w2 * w2)) - g1
    r2 = tau[1] - h * w1 * w1 - g2
    det = m11 * d4 - m12 * m12
    return ca.vertcat(w1, w2, (d4 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det)


def rk4_map(params: ArmParams, step: float, substeps: int) -> ca.Function:
    """F(x, τ): the state after ``step`` seconds of τ held, by ``substeps`` RK4 steps."""
    x = ca.SX.sym("x", 4)
    tau = ca.SX.sym("tau", 2)
    f = ca.Function("f", [x, tau], [forward_dynamics_expr(params, x, tau)])
    h = step / substeps
    xk = x
    for _ in range(substeps):
        k1 = f(xk, tau)
        k2 = f(xk + 0.5 * h * k1, tau)
        k3 = f(xk + 0.5 * h * k2, tau)
        k4 = f(xk + h * k3, tau)
        xk = xk + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("F", [x, tau], [xk])


def _is_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` is a Ctrl-C that CasADi's Python layer wrapped in another exception.

    CasADi reports a ``KeyboardInterrupt`` raised inside its callbacks as a ``RuntimeError``
    naming it; one raised by the signal handler while CasADi's C code runs (the solver's call,
    a ``DM.__array__`` conversion) comes back as ``SystemError`` with the interrupt as its cause.
    """
    seen: BaseException | None = exc
    while seen is not None:
        if isinstance(seen, KeyboardInterrupt) or "KeyboardInterrupt" in str(seen):
            return True
        seen = seen.__cause__ or seen.__context__
    return signals.received() is not None


class NonlinearMPC(BoxedController):
    """Multiple-shooting NMPC (FATROP, IPOPT or SQP), warm-started from the previous solution.

    Implements :class:`~twolink_mj.control.protocol.Controller` and ``Logged`` (call it every
    ``spec.period``). It has no synthetic control, so ``control`` returns (τ1, τ2) alone.

    Attributes:
        params: the controller's nominal arm model.
        spec: horizon, weights and solver settings.
        q_target: desired joint angles θd [rad], (2,).
        limits: the torque box, or None.
        log: the per-call log.
    """

    def __init__(
        self,
        params: ArmParams,
        q_target: tuple[float, float],
        *,
        spec: NMPCSpec | None = None,
        tau_max: TauMax = None,
    ) -> None:
        super().__init__(params, q_target, tau_max)
        self.spec = spec if spec is not None else NMPCSpec()
        self._f = rk4_map(self.params, self.spec.step, self.spec.substeps)
        # IPOPT and the SQP get the NLP expanded to one SX graph; FATROP an MX graph that calls
        # F once per stage, whose functions are compiled (``_fatrop``).
        self._sym: Any = ca.MX if self.spec.solver == "fatrop" else ca.SX
        self._compiled = False
        self._build()
        self._reset_state()

    @property
    def compiled(self) -> bool:
        """Whether the NLP's functions run as compiled C (FATROP with a C compiler only)."""
        return self._compiled

    def _build(self) -> None:
        par = self._sym.sym("p", 6)  # x0 (4) and θd (2)
        qd = par[4:6]
        tau_hold = gravity_expr(self.params, qd)
        self._shooting(par, lambda k: (qd, None, tau_hold))

    def _shooting(self, par: Any, stage: Callable[[int], tuple[Any, Any, Any]]) -> None:
        """Build the multiple-shooting NLP over the horizon and its solver.

        Args:
            par: the NLP's parameters, x0 first (4).
            stage: k -> (θ reference, θ̇ reference or None for 0, τ reference) of the node
                k + 1 and the interval k, as CasADi expressions of ``par``.
        """
        s = self.spec
        n = s.horizon
        f, sym = self._f, self._sym
        xs = [sym.sym(f"x{k}", 4) for k in range(n + 1)]
        us = [sym.sym(f"u{k}", 2) for k in range(n)]
        cost = sym(0.0)
        gaps = [xs[0] - par[0:4]]
        for k in range(n):
            q_ref, w_ref, tau_ref = stage(k)
            gaps.append(xs[k + 1] - f(xs[k], us[k]))
            cost += s.r * ca.sumsqr(us[k] - tau_ref)
            e = xs[k + 1][0:2] - q_ref
            w = xs[k + 1][2:4] if w_ref is None else xs[k + 1][2:4] - w_ref
            if k + 1 < n:
                cost += s.q_e * ca.sumsqr(e) + s.q_d * ca.sumsqr(w)
            else:
                cost += s.p_e * ca.sumsqr(e) + s.p_d * ca.sumsqr(w)
        # Variables ordered stage by stage (x_0, τ_0, x_1, τ_1, ..), which keeps the KKT
        # matrix banded for IPOPT's sparse solver and is the order FATROP needs.
        blocks = []
        for k in range(n):
            blocks += [xs[k], us[k]]
        blocks.append(xs[n])
        z = ca.vertcat(*blocks)
        nlp: dict[str, Any] = {"x": z, "p": par, "f": cost, "g": ca.vertcat(*gaps)}
        self._finish_build(nlp, int(z.shape[0]))

    def _finish_build(self, nlp: dict[str, Any], n_z: int) -> None:
        """The solver of ``nlp`` (n_z variables, stage by stage) and the torque bounds."""
        s = self.spec
        n = s.horizon
        opts: dict[str, Any] = {"expand": self._sym is ca.SX, "print_time": False}
        if s.solver == "ipopt":
            opts |= {
                "ipopt.print_level": 0,
                "ipopt.sb": "yes",
                "ipopt.max_iter": s.max_iter,
                "ipopt.tol": s.tol,
                "ipopt.warm_start_init_point": "yes",
                "ipopt.mu_init": 1e-3,
            }
            self._solver = ca.nlpsol("nmpc", "ipopt", nlp, opts)
        elif s.solver == "fatrop":
            opts |= {
                # The stage structure (x_k, τ_k blocks, gaps x_{k+1} - F) is read from the
                # sparsity; every constraint is an equality (the gaps and x_0 = x).
                "structure_detection": "auto",
                "equality": [True] * (4 * (n + 1)),
                "fatrop.print_level": 0,
                "fatrop.max_iter": s.max_iter,
                "fatrop.tol": s.tol,
                # The warm start is near the solution: a small initial barrier, and bounds
                # that push the guess inside the box only by a hair (the defaults, 1e-2,
                # move a torque at its bound 0.5 N m inwards and cost an iteration or two).
                # A barrier of 1e-8 (below tol) takes a median of 2 iterations per call on
                # the paper's maneuver, against 3 at 1e-5 and 4 at 1e-4 (measured).
                "fatrop.mu_init": 1e-8,
                "fatrop.bound_push": 1e-6,
                "fatrop.bound_frac": 1e-6,
            }
            self._solver = self._fatrop(nlp, opts)
        else:
            opts |= {
                "qpsol": "qrqp",
                "qpsol_options": {
                    "print_iter": False,
                    "print_header": False,
                    "error_on_fail": False,
                },
                "max_iter": s.max_iter,
                "tol_pr": s.tol,
                "tol_du": s.tol,
                "print_header": False,
                "print_iteration": False,
                "print_status": False,
            }
            self._solver = ca.nlpsol("nmpc", "sqpmethod", nlp, opts)
        self._n_z = n_z
        self._n_g = 4 * (n + 1)
        tmax = (np.inf, np.inf) if self.limits is None else self.limits.tau_max
        lbz = np.full(self._n_z, -np.inf)
        ubz = np.full(self._n_z, np.inf)
        self._u_index = np.array([6 * k + 4 + i for k in range(n) for i in range(2)])
        lbz[self._u_index] = np.tile((-tmax[0], -tmax[1]), n)
        ubz[self._u_index] = np.tile(tmax, n)
        self._nlp_io = BufferedNLP(self._solver)
        self._nlp_io.lbx[:], self._nlp_io.ubx[:] = lbz, ubz  # the same at every call; g = 0
        self._lbz, self._ubz = lbz, ubz
        self._shift = self._shift_matrix()

    def _fatrop(self, nlp: dict[str, Any], opts: dict[str, Any]) -> ca.Function:
        """FATROP on ``nlp`` (an MX graph), its functions compiled to C where a compiler is found.

        The solver's oracle and the derivatives it evaluates (:mod:`.compiled`), the
        constraint Jacobian and the Hessian of the Lagrangian built stage by stage
        (``_stagewise_jacobian``, ``_stagewise_hessian``), are generated as C and loaded back
        as the NLP, without the virtual machine's dispatch of each operation. Without a
        compiler the graph (with CasADi's own derivatives) is expanded to SX for CasADi's
        virtual machine.
        """
        self._nlp = nlp  # the MX graph, for tests to build CasADi's own functions from
        graph = ca.nlpsol("nmpc", "fatrop", nlp, opts)
        hess, jac = graph.get_function("nlp_hess_l"), graph.get_function("nlp_jac_g")
        own = {
            "nlp_hess_l": self._stagewise_hessian(nlp, hess.sparsity_out(1)),
            "nlp_jac_g": self._stagewise_jacobian(nlp, jac.sparsity_out(1)),
        }
        # The functions the library is made of, on CasADi's virtual machine (tests compare).
        self._nlp_functions = nlp_functions(graph, own)
        path = library("nmpc_nlp", self._nlp_functions)
        self._compiled = path is not None
        if path is None:
            return ca.nlpsol("nmpc", "fatrop", nlp, opts | {"expand": True})
        return ca.nlpsol("nmpc", "fatrop", str(path), opts)

    def _stagewise_jacobian(self, nlp: dict[str, Any], pattern: ca.Sparsity) -> ca.Function:
        """``nlp_jac_g`` of the shooting NLP, stage by stage, its Jacobian on ``pattern``.

        (x, p) -> (g, ∂g/∂z), as CasADi's own: the rows of x_0 - p[0:4] are (I, 0, ..), those
        of the gap x_{k+1} - F(x_k, τ_k) are -∂F/∂(x_k, τ_k) and I on x_{k+1}; F and its
        Jacobian come from one SX function (2.8k operations), where CasADi's MX graph takes a
        forward pass of six directions through each call of F (3.4k) and F again.
        """
        z, par, n = nlp["x"], nlp["p"], self.spec.horizon
        x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 2)
        f = self._f(x, u)
        stage = ca.Function("stage_jacobian", [x, u], [f, ca.jacobian(f, ca.vertcat(x, u))])
        n_z = int(z.shape[0])
        eye = ca.MX(ca.DM.eye(4))
        gaps, rows = [z[0:4] - par[0:4]], [ca.horzcat(eye, ca.MX(4, n_z - 4))]
        for k in range(n):
            value, jac = stage(z[6 * k : 6 * k + 4], z[6 * k + 4 : 6 * k + 6])
            gaps.append(z[6 * k + 6 : 6 * k + 10] - value)
            after = n_z - 6 * k - 10
            rows.append(ca.horzcat(ca.MX(4, 6 * k), -jac, eye, ca.MX(4, after)))
        jacobian = ca.vertcat(*rows)
        if not jacobian.sparsity().is_subset(pattern):
            raise AssertionError("the stage-wise Jacobian leaves CasADi's pattern")
        return ca.Function(
            "nlp_jac_g",
            [z, par],
            [ca.vertcat(*gaps), ca.project(jacobian, pattern)],
            ["x", "p"],
            ["g", "jac_g_x"],
        )

    def _stagewise_hessian(self, nlp: dict[str, Any], pattern: ca.Sparsity) -> ca.Function:
        """``nlp_hess_l`` of the shooting NLP, stage by stage, its Hessian on ``pattern``.

        (x, p, λ_f, λ_g) -> (∇L, ∇²L) over z, L = λ_f f + λ_gᵀ g, as CasADi's own. The cost is
        quadratic with constant weights, so its Hessian is a constant matrix; the gap
        x_{k+1} - F(x_k, τ_k) adds -λ_{k+1}ᵀ F(x_k, τ_k), whose gradient and Hessian over
        (x_k, τ_k) come from one SX function of F (8.2k operations, the gradient on the way).
        CasADi's ``nlp_hess_l`` of the MX graph (a reverse pass through each call of F for the
        gradient, forward over reverse for the Hessian) computes the same values with about a
        third more operations per stage.
        """
        z, par, n = nlp["x"], nlp["p"], self.spec.horizon
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", 4 * (n + 1))
        x, u, lam = ca.SX.sym("x", 4), ca.SX.sym("u", 2), ca.SX.sym("lam", 4)
        hess_f, grad_f = ca.hessian(ca.dot(lam, self._f(x, u)), ca.vertcat(x, u))
        stage = ca.Function("stage_curvature", [x, u, lam], [hess_f, grad_f])
        cost_hessian = ca.hessian(nlp["f"], z)[0]
        if ca.depends_on(cost_hessian, ca.vertcat(z, par)):
            raise AssertionError("the NMPC's cost is not quadratic with constant weights")
        cost = ca.Function("cost_hessian", [z, par], [cost_hessian])(0.0, 0.0)
        hessians, gradients = [], []
        for k in range(n):
            h, g = stage(
                z[6 * k : 6 * k + 4], z[6 * k + 4 : 6 * k + 6], lam_g[4 * k + 4 : 4 * k + 8]
            )
            hessians.append(-h)
            gradients.append(-g)
        hess = lam_f * ca.MX(cost) + ca.diagcat(*hessians, ca.MX(4, 4))
        if not hess.sparsity().is_subset(pattern):
            raise AssertionError("the stage-wise Hessian leaves CasADi's pattern")
        # g without F: x_0 - p[0:4], then the nodes x_1 .. x_N (node k is z[6k : 6k + 4]).
        linear = ca.vertcat(z[0:4] - par[0:4], *(z[6 * k : 6 * k + 4] for k in range(1, n + 1)))
        grad = ca.gradient(lam_f * nlp["f"] + ca.dot(lam_g, linear), z)
        grad += ca.vertcat(*gradients, ca.MX(4, 1))
        return ca.Function(
            "nlp_hess_l",
            [z, par, lam_f, lam_g],
            [grad, ca.project(hess, pattern)],
            ["x", "p", "lam_f", "lam_g"],
            ["grad_gamma_x", "hess_gamma_x_x"],
        )

    def _parameters(self, t: float, x0: np.ndarray) -> np.ndarray:
        """The NLP's parameters at time t [s] from state x0: x0 and θd, (6,)."""
        return np.concatenate((x0, self.q_target))

    def _reset_state(self) -> None:
        """Forget the warm start."""
        self._z0: np.ndarray | None = None
        self._lam_x: np.ndarray | None = None
        self._lam_g: np.ndarray | None = None

    def _initial_guess(self, x0: np.ndarray) -> np.ndarray:
        """The first call's guess: a plan from x0, (n_z,).

        FATROP starts from a clipped PD law about θd with gravity (gains ``_GUESS_KP``,
        ``_GUESS_KD``, torques clipped to the box) rolled out by F. Its barrier starts small
        (a warm start's), so a first guess near the solution matters: on the paper's maneuver
        at 50 N m this takes the first call from 43 iterations to 17 (measured; gains 100, 20
        took 16 but their rollout can diverge unconstrained, where RK4's step is too long for
        that damping). IPOPT and the SQP hold x0 with gravity-compensating torques (clipped),
        the guess their golden runs were taken from.
        """
        n = self.spec.horizon
        lo, hi = self._lbz[4:6], self._ubz[4:6]
        x = np.asarray(x0, dtype=float)
        if self.spec.solver != "fatrop":
            _, _, _, b1, b2 = self._terms(float(x[0]), float(x[1]), 0.0, 0.0)
            return np.concatenate((np.tile(np.concatenate((x, np.clip((b1, b2), lo, hi))), n), x))
        qd = np.asarray(self.q_target, dtype=float)
        z = np.empty(self._n_z)
        for k in range(n):
            _, _, _, g1, g2 = self._terms(float(x[0]), float(x[1]), 0.0, 0.0)
            tau = np.clip(np.array((g1, g2)) + _GUESS_KP * (qd - x[:2]) - _GUESS_KD * x[2:], lo, hi)
            z[6 * k : 6 * k + 4] = x
            z[6 * k + 4 : 6 * k + 6] = tau
            x = np.asarray(self._f(x, tau)).reshape(-1)
        z[-4:] = x
        return z

    def _warm_start(self, z: np.ndarray) -> np.ndarray:
        """The next call's guess from this call's solution z, (n_z,).

        FATROP (which takes no multipliers) starts from the plan moved on by one period:
        states and torques linearly interpolated at t_k + period, held after the horizon
        (``_shift_matrix``). This saves about a fifth of its iterations on the paper's maneuver
        (measured); IPOPT and the SQP start from z itself, with its multipliers.
        """
        if self.spec.solver != "fatrop":
            return z.copy()
        out: np.ndarray = self._shift @ z
        return out

    def _shift_matrix(self) -> np.ndarray:
        """The shift of ``_warm_start`` as one matrix on z, (n_z, n_z).

        Linear interpolation at t_k + period of the nodes x_0..x_N and of the torques
        τ_0..τ_{N-1}, each held after the horizon; node j's state is z[6j : 6j+4] and interval
        j's torque z[6j+4 : 6j+6], so each block of the matrix acts on one of those index sets.
        """
        s = self.spec

        def along(m: int) -> np.ndarray:
            t = s.step * np.arange(m)
            return np.column_stack([np.interp(t + s.period, t, e) for e in np.eye(m)])

        shift = np.zeros((self._n_z, self._n_z))
        for first, count, m in ((0, 4, s.horizon + 1), (4, 2, s.horizon)):
            for i in range(first, first + count):
                rows = 6 * np.arange(m) + i
                shift[np.ix_(rows, rows)] = along(m)
        return shift

    def _solve(self, z0: np.ndarray, par: np.ndarray) -> tuple[np.ndarray, str, int, Any]:
        """One solve from the guess z0 with parameters ``par`` (:class:`.BufferedNLP`).

        Returns:
            (z, status, iterations, (λ_x, λ_g)) as numpy arrays and names; the multipliers are
            None for FATROP, which takes none to warm-start from.
        """
        io = self._nlp_io
        io.x0[:], io.p[:] = z0, par
        for guess, lam in ((io.lam_x0, self._lam_x), (io.lam_g0, self._lam_g)):
            guess[:] = 0.0 if lam is None else lam
        stats = io.solve()
        signals.check()  # CasADi turns a Ctrl-C inside the solver into a failed solve
        iterations = int(stats.get("iter_count", 0))
        if self.spec.solver == "fatrop":
            # FATROP's return_status is a number (0: converged); its limit is the iterations.
            if stats.get("success"):
                status = "solved"
            else:
                status = "max_iter" if iterations >= self.spec.max_iter else "failed"
        else:
            status = _STATUS.get(str(stats.get("return_status")), "failed")
            if status == "failed" and stats.get("success"):
                status = "solved"
        if self.spec.solver == "fatrop":
            return io.x.copy(), status, iterations, (None, None)
        return io.x.copy(), status, iterations, (io.lam_x.copy(), io.lam_g.copy())

    def control(self, t: float, q1: float, q2: float, w1: float, w2: float) -> tuple[float, float]:
        """Torques [N m] for the measured state."""
        start = time.perf_counter()
        x0 = np.array((q1, q2, w1, w2))
        z0 = self._initial_guess(x0) if self._z0 is None else self._z0
        z0[0:4] = x0
        try:
            z, status, iterations, lam = self._solve(z0, self._parameters(t, x0))
        except (RuntimeError, SystemError) as exc:
            if _is_interrupt(exc):
                raise KeyboardInterrupt from None
            raise
        fallback = status != "solved" or not np.all(np.isfinite(z))
        if fallback:
            self._z0 = self._lam_x = self._lam_g = None
            z = np.nan_to_num(z, nan=0.0, posinf=0.0, neginf=0.0)
        else:
            self._z0 = self._warm_start(z)
            self._lam_x, self._lam_g = lam
        tau1, tau2 = float(z[4]), float(z[5])
        # IPOPT stays strictly inside bounds; "at the limit" allows its barrier's margin.
        tol = AT_LIMIT_TOL
        if self.limits is not None:
            tol = max(AT_LIMIT_TOL, 1e-4 * max(self.limits.tau_max))
        nan = float("nan")
        tau1, tau2, _, _ = self.finish(
            start, self._terms(q1, q2, w1, w2), tau1, tau2, nan, nan, status,
            fallback=fallback, iterations=iterations, at_limit_tol=tol,
        )  # fmt: skip
        return tau1, tau2

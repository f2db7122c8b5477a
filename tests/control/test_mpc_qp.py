"""The constrained MPC: the torque box at every step, KKT optimality, failures with a status."""

from __future__ import annotations

import itertools

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from twolink_mj.control.active_set import solve_on_active_set
from twolink_mj.control.baselines import one_step_clipped
from twolink_mj.control.mpc_problem import MPCSpec
from twolink_mj.control.mpc_qp import ConstrainedMPC, QPSolution
from twolink_mj.control.offset_free import OffsetFreeMPC
from twolink_mj.errors import ConfigError
from twolink_mj.experiments.catalog.controllers import DEFAULT_MPC
from twolink_mj.plant import dynamics
from twolink_mj.plant.builder import build_plant
from twolink_mj.plant.torque_box import TorqueLimits
from twolink_mj.runs.config import PAPER_Q0, PAPER_QD, paper_joints
from twolink_mj.sim.closed_loop import simulate
from twolink_mj.sim.metrics import run_metrics
from twolink_mj.sim.trajectory import InitialState

TIGHT = 50.0  # [N m]: the paper's design asks for 120 N m at t = 0


class Recorder:
    """Wraps a ConstrainedMPC and keeps every QP it solved."""

    def __init__(self, mpc: ConstrainedMPC) -> None:
        self.mpc = mpc
        self.params = mpc.params
        self.q_target = mpc.q_target
        self.linearizing_torque = mpc.linearizing_torque
        self.solutions: list[object] = []

    def reset(self, t0, q, qdot):
        self.mpc.reset(t0, q, qdot)

    def control(self, t, q1, q2, w1, w2):
        out = self.mpc.control(t, q1, q2, w1, w2)
        sol = self.mpc.last_solution()
        if sol is not None:
            self.solutions.append(sol)
        return out


def _run(model, controller, duration=1.5):
    plant = build_plant(limits=TorqueLimits((TIGHT, TIGHT)))
    return simulate(plant, controller, InitialState(PAPER_Q0), duration=duration, target=PAPER_QD)


@pytest.mark.parametrize(
    "spec, constraints",
    [
        (MPCSpec.paper(paper_joints()[0]), "frozen"),
        (DEFAULT_MPC, "frozen"),
        (DEFAULT_MPC, "predicted"),
    ],
    ids=["N=1", "N=20 frozen", "N=20 predicted"],
)
def test_torque_box_holds_commanded_and_applied_at_every_step(model, params, spec, constraints):
    mpc = ConstrainedMPC(params, spec, PAPER_QD, tau_max=TIGHT, constraints=constraints)
    traj = _run(model, mpc)
    rec = mpc.control_record()
    assert rec.n == traj.n
    assert np.abs(traj.tau).max() <= TIGHT + 1e-6
    assert np.abs(traj.tau_applied).max() <= TIGHT + 1e-6
    # The QP's own torque, before the final clip, met the box to the solver's tolerance.
    assert rec.excess.max() <= 1e-6
    # The limit was really in play, and every solve succeeded.
    assert rec.at_limit.any(axis=1).sum() > 100
    assert rec.status_counts().get("solved", 0) > 100
    assert rec.failures() == 0 and not rec.fallback.any()


def _brute_force_qp(p, q, a, lo, hi):
    """Optimal value of min ½xᵀPx + qᵀx, lo <= Ax <= hi, by enumerating active sets."""
    m, n = a.shape
    best = np.inf
    for active in itertools.product((None, "lo", "hi"), repeat=m):
        rows = [i for i, s in enumerate(active) if s is not None]
        if len(rows) > n:
            continue
        b = np.array([lo[i] if active[i] == "lo" else hi[i] for i in rows])
        ar = a[rows]
        kkt = np.block([[p, ar.T], [ar, np.zeros((len(rows), len(rows)))]])
        try:
            sol = np.linalg.solve(kkt, np.r_[-q, b])
        except np.linalg.LinAlgError:
            continue
        x = sol[:n]
        ax = a @ x
        if np.all(ax >= lo - 1e-9) and np.all(ax <= hi + 1e-9):
            best = min(best, 0.5 * x @ p @ x + q @ x)
    return best


def test_qp_solutions_satisfy_kkt_to_solver_tolerance(model, params):
    spec = MPCSpec(
        horizon=10, control_horizon=3, step=0.05, q_e=1.0, q_d=0.02, p_e=1.0, p_d=0.02, r=3e-3
    )
    mpc = ConstrainedMPC(params, spec, PAPER_QD, tau_max=TIGHT, eps=1e-7)
    rec = Recorder(mpc)
    _run(model, rec, duration=1.0)
    assert len(rec.solutions) > 50
    eps = mpc.eps
    for sol in rec.solutions:
        p, q, a, x, y = sol.P, sol.q, sol.A, sol.x, sol.y
        ax = a @ x
        grad = p @ x + q + a.T @ y
        scale = max(np.abs(p @ x).max(), np.abs(a.T @ y).max(), np.abs(q).max())
        assert np.abs(grad).max() <= eps + eps * scale
        assert (
            np.maximum(0, np.maximum(ax - sol.u, sol.l - ax)).max() <= eps + eps * np.abs(ax).max()
        )
        # Multipliers only on active rows, with the sign of the bound they hold.
        gap = np.where(y > 0, sol.u - ax, ax - sol.l)
        assert np.max(np.abs(y) * gap) <= eps * (1 + np.abs(y).max())
        kkt = sol.kkt()
        assert kkt.stationarity == pytest.approx(np.abs(grad).max(), abs=1e-12)
    # The optimum itself, against an independent active-set enumeration on a few of them.
    for sol in rec.solutions[:: max(1, len(rec.solutions) // 5)]:
        best = _brute_force_qp(sol.P, sol.q, sol.A, sol.l, sol.u)
        value = 0.5 * sol.x @ sol.P @ sol.x + sol.q @ sol.x
        assert value == pytest.approx(best, rel=1e-6, abs=1e-6)


def test_constrained_mpc_settles_no_slower_than_the_clipped_one_step_law(model, params):
    def settle(controller):
        traj = _run(model, controller, duration=3.0)
        return [j.settling_time for j in run_metrics(traj).joints]

    clipped = settle(one_step_clipped(params, paper_joints(), PAPER_QD, tau_max=TIGHT))
    multi = settle(ConstrainedMPC(params, DEFAULT_MPC, PAPER_QD, tau_max=TIGHT))
    one_step_qp = settle(
        ConstrainedMPC(params, MPCSpec.paper(paper_joints()[0]), PAPER_QD, tau_max=TIGHT)
    )
    assert all(np.isfinite(clipped + multi + one_step_qp))
    # The N-step MPC plans the saturated phase and settles both joints no later.
    assert max(multi) <= max(clipped)
    # What is true of the one-step problem under the box: the QP's optimal v sacrifices
    # joint 2 (equal weights; joint 1 alone saturates, so clipping τ1 leaves τ2 free and joint
    # 2 keeps its unconstrained acceleration), so joint 2 settles later than with clipping.
    assert one_step_qp[0] <= clipped[0]
    assert one_step_qp[1] > clipped[1]


@pytest.mark.parametrize("qp_solver", ["daqp", "osqp"])
def test_an_infeasible_qp_reports_its_status_and_uses_the_fallback(params, qp_solver):
    # A rate limit of 1 rad/s while joint 1 already turns at 5 rad/s: no torque in the box can
    # bring the rate back within 1 rad/s at the first prediction step.
    mpc = ConstrainedMPC(
        params, DEFAULT_MPC, PAPER_QD, tau_max=TIGHT, qdot_max=1.0, qp_solver=qp_solver
    )
    tau1, tau2, v1, v2 = mpc.control(0.0, PAPER_Q0[0], PAPER_Q0[1], 5.0, 0.0)
    rec = mpc.control_record()
    assert rec.status == ("infeasible",)
    assert rec.fallback.tolist() == [True]
    assert rec.failures() == 1
    assert mpc.last_solution() is None
    assert abs(tau1) <= TIGHT and abs(tau2) <= TIGHT
    # The fallback is the unconstrained optimum with its torque clipped: τ1 saturates.
    assert abs(tau1) == TIGHT
    # Within the rate limit the same controller solves normally.
    mpc.control(0.0, PAPER_Q0[0], PAPER_Q0[1], 0.5, 0.0)
    assert mpc.log.status[-1] in ("solved", "inactive")


@pytest.mark.parametrize("qp_solver", ["daqp", "osqp"])
def test_a_solver_that_stops_early_reports_max_iter(params, qp_solver):
    mpc = ConstrainedMPC(
        params, DEFAULT_MPC, PAPER_QD, tau_max=TIGHT, max_iter=1, qp_solver=qp_solver
    )
    mpc.control(0.0, *PAPER_Q0, 0.0, 0.0)
    assert mpc.log.status == ["max_iter"] and mpc.log.fallback == [True]


@pytest.mark.parametrize("qp_solver", ["daqp", "osqp"])
@pytest.mark.parametrize("constraints", ["frozen", "predicted"])
def test_a_nan_measurement_is_reported_and_does_not_poison_the_next_solve(
    params, constraints, qp_solver
):
    mpc = ConstrainedMPC(
        params, DEFAULT_MPC, PAPER_QD, tau_max=TIGHT, constraints=constraints, qp_solver=qp_solver
    )
    mpc.control(0.0, float("nan"), PAPER_Q0[1], 0.0, 0.0)
    assert mpc.log.status[0] not in ("solved", "inactive") and mpc.log.fallback == [True]
    tau1, tau2, _, _ = mpc.control(0.0, *PAPER_Q0, 0.0, 0.0)
    # DAQP holds the active row to round-off (1e-14 N m), inside or out before the clip.
    assert mpc.log.status[1] == "solved" and abs(tau1) == pytest.approx(TIGHT, abs=1e-9)
    assert abs(tau2) <= TIGHT


def test_bad_settings_are_refused(params):
    with pytest.raises(ConfigError, match="constraints"):
        ConstrainedMPC(params, DEFAULT_MPC, PAPER_QD, tau_max=TIGHT, constraints="future")
    with pytest.raises(ConfigError, match="tau_max"):
        ConstrainedMPC(params, DEFAULT_MPC, PAPER_QD, tau_max=-5.0)
    with pytest.raises(ConfigError, match="qdot_max"):
        ConstrainedMPC(params, DEFAULT_MPC, PAPER_QD, qdot_max=0.0)
    with pytest.raises(ConfigError, match="qp_solver = 'qpoases'; valid"):
        ConstrainedMPC(params, DEFAULT_MPC, PAPER_QD, tau_max=TIGHT, qp_solver="qpoases")


# The configurations of the comparison's constrained MPCs, and one with rate rows as well.
CONFIGS = {
    "mpc_n1": dict(spec=MPCSpec.paper(paper_joints()[0])),
    "mpc": dict(spec=DEFAULT_MPC),
    "mpc_pred": dict(spec=DEFAULT_MPC, constraints="predicted"),
    "mpc_rate": dict(spec=DEFAULT_MPC, qdot_max=6.0),
}


def _csc(dense: np.ndarray) -> sp.csc_matrix:
    """``dense``'s nonzeros as a CSC matrix, built directly (scipy's conversions from a dense
    array cost more than OSQP's solve on these small QPs)."""
    nonzero = dense.T != 0.0  # column by column
    rows = np.nonzero(nonzero)[1].astype(np.int32)
    starts = np.concatenate(([0], np.cumsum(nonzero.sum(axis=1)))).astype(np.int32)
    return sp.csc_matrix((dense.T[nonzero], rows, starts), shape=dense.shape)


def _osqp_polished(sol: QPSolution) -> tuple[np.ndarray, np.ndarray]:
    """OSQP's polished solution of the same QP, from a fresh solver (the reference).

    Polishing at OSQP's default of 3 refinement steps leaves up to 4e-8 from the exact solution
    of the active set on these QPs (its KKT system is regularized by 1e-6); 10 steps take it to
    round-off, which is what 1e-9 can be checked against.
    """
    solver = osqp.OSQP()
    solver.setup(
        _csc(np.triu(sol.P)), sol.q, _csc(sol.A), sol.l, sol.u,
        verbose=False, eps_abs=1e-7, eps_rel=1e-7, max_iter=100_000, polishing=True,
        polish_refine_iter=10,
    )  # fmt: skip
    result = solver.solve(raise_error=False)
    assert result.info.status_val == osqp.SolverStatus.OSQP_SOLVED
    assert result.info.status_polish == 1  # polished: the exact active set was found
    return np.asarray(result.x), np.asarray(result.y)


def _assert_same_as_osqp(sol: QPSolution) -> None:
    x, y = _osqp_polished(sol)
    np.testing.assert_array_equal(sol.y != 0.0, y != 0.0)  # the same active set
    np.testing.assert_array_less(np.abs(sol.x - x), 1e-9)  # [rad/s^2]


def _osqp_status(p, q, a, lo, hi) -> int:
    solver = osqp.OSQP()
    solver.setup(
        _csc(np.triu(p)), q, _csc(a), lo, hi,
        verbose=False, eps_abs=1e-7, eps_rel=1e-7, max_iter=100_000,
    )  # fmt: skip
    return solver.solve(raise_error=False).info.status_val


@pytest.mark.parametrize("config", list(CONFIGS))
def test_daqp_equals_osqps_polished_solution_on_1000_random_states(params, config):
    kw = dict(CONFIGS[config])
    mpc = ConstrainedMPC(params, kw.pop("spec"), PAPER_QD, tau_max=TIGHT, **kw)
    posed: list[np.ndarray] = []  # q, A, l, u of the last QP posed
    solve = mpc._solve_qp

    def spy(a, lo, hi, z_free, linear_term):
        posed[:] = [linear_term(), a.copy(), lo, hi]
        return solve(a, lo, hi, z_free, linear_term)

    mpc._solve_qp = spy
    rng = np.random.default_rng(1000)
    solved = active_rows = infeasible = 0
    while solved < 1000:
        q = rng.uniform(-np.pi, np.pi, 2)
        w = rng.uniform(-4.0, 4.0, 2)
        mpc.control(0.0, q[0], q[1], w[0], w[1])
        status = mpc.log.status[-1]
        if status == "inactive":  # the unconstrained optimum was inside the box: no QP
            continue
        if status == "infeasible":  # the predicted box can be (a fast joint, a large bias)
            infeasible += 1
            if infeasible > 100:  # OSQP's certificate is slow to come: check the first 100
                continue
            assert _osqp_status(mpc.problem.qp_hessian, *posed) in (
                osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
                osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE,
            )
            continue
        assert status == "solved"
        sol = mpc.last_solution()
        assert sol is not None
        _assert_same_as_osqp(sol)
        solved += 1
        active_rows += int(np.count_nonzero(sol.y))
    assert active_rows >= 1000  # every solved QP had an active row
    assert infeasible == 0 or config in ("mpc_pred", "mpc_rate")


@pytest.mark.parametrize("config", ["mpc_n1", "mpc", "mpc_pred", "mpc_of"])
def test_daqp_equals_osqps_polished_solution_at_every_call_of_a_run(model, params, config):
    if config == "mpc_of":  # the box shifted by the observer's d̂ at every call
        mpc: ConstrainedMPC = OffsetFreeMPC(params, DEFAULT_MPC, PAPER_QD, tau_max=TIGHT)
    else:
        kw = dict(CONFIGS[config])
        mpc = ConstrainedMPC(params, kw.pop("spec"), PAPER_QD, tau_max=TIGHT, **kw)
    rec = Recorder(mpc)
    _run(model, rec, duration=1.5)
    assert len(rec.solutions) > 100
    for sol in rec.solutions:
        _assert_same_as_osqp(sol)


def test_the_predicted_box_uses_m_and_b_of_the_batched_dynamics_along_the_plan(params, rng):
    mpc = ConstrainedMPC(params, DEFAULT_MPC, PAPER_QD, tau_max=TIGHT, constraints="predicted")
    nu = DEFAULT_MPC.control_horizon
    for _ in range(20):
        mpc._plan = rng.uniform(-30.0, 30.0, mpc._n_moves).tolist()
        xi1, xi2 = rng.uniform(-2.0, 2.0, 2), rng.uniform(-2.0, 2.0, 2)
        q0 = (xi1[0] + PAPER_QD[0], xi2[0] + PAPER_QD[1])
        a, lo, hi, _ = mpc._rows(q0[0], q0[1], xi1[1], xi2[1], xi1, xi2)
        # The states of steps 0..N-1: now, then the plan's prediction (independently here).
        plan = np.array(mpc._plan)
        x1 = mpc.problem.sx @ xi1 + mpc.problem.su @ plan[0::2]
        x2 = mpc.problem.sx @ xi2 + mpc.problem.su @ plan[1::2]
        q = np.column_stack((np.r_[xi1[0], x1[0:-2:2]], np.r_[xi2[0], x2[0:-2:2]])) + PAPER_QD
        w = np.column_stack((np.r_[xi1[1], x1[1:-2:2]], np.r_[xi2[1], x2[1:-2:2]]))
        m = dynamics.mass_matrix(params, q)
        bias = (dynamics.coriolis(params, q, w) + dynamics.gravity(params, q)).reshape(-1)
        for k in range(DEFAULT_MPC.horizon):  # block k bounds M_k times move min(k, Nu-1)
            j = min(k, nu - 1)
            np.testing.assert_allclose(a[2 * k : 2 * k + 2, 2 * j : 2 * j + 2], m[k], rtol=1e-13)
            assert np.count_nonzero(a[2 * k : 2 * k + 2]) == 4
        np.testing.assert_allclose(hi, TIGHT - bias, rtol=1e-12, atol=1e-11)
        np.testing.assert_allclose(lo, -TIGHT - bias, rtol=1e-12, atol=1e-11)


def _guess(sol: QPSolution, mpc: ConstrainedMPC, active, *, frozen: bool):
    """solve_on_active_set on a logged QP, its z0 = -P⁻¹ q solved here (not the controller's)."""
    z0 = -np.linalg.solve(sol.P, sol.q)
    return solve_on_active_set(
        sol.A, sol.l, sol.u, z0.tolist(), active,
        spread_h_inv=np.repeat(0.5 * np.linalg.inv(mpc.problem.hessian), 2, axis=1).tolist(),
        row_move=mpc._row_move, primal_tol=1e-9,
        frozen_mass=(sol.A[0, 0], sol.A[0, 1], sol.A[1, 1]) if frozen else None,
    )  # fmt: skip


@pytest.mark.parametrize("config", ["mpc", "mpc_pred"])
def test_the_active_set_guess_is_osqps_solution_or_refused(params, config):
    kw = dict(CONFIGS[config])
    mpc = ConstrainedMPC(params, kw.pop("spec"), PAPER_QD, tau_max=TIGHT, **kw)
    rng = np.random.default_rng(21)
    checked = refused = 0
    while checked < 300:
        q, w = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-4.0, 4.0, 2)
        mpc.reset(0.0, (0.0, 0.0), (0.0, 0.0))  # a fresh plan and no guess: DAQP solves
        mpc.control(0.0, q[0], q[1], w[0], w[1])
        sol = mpc.last_solution()
        if sol is None or np.count_nonzero(sol.y) > 2:
            continue
        x_ref, y_ref = _osqp_polished(sol)
        rows = np.flatnonzero(y_ref)
        right = tuple((int(r), 1 if y_ref[r] > 0 else -1) for r in rows)
        for frozen in (True, False) if config == "mpc" else (False,):
            found = _guess(sol, mpc, right, frozen=frozen)
            assert found is not None  # the true active set is accepted ...
            np.testing.assert_array_less(np.abs(np.array(found[0]) - x_ref), 1e-9)
            np.testing.assert_allclose(found[1], y_ref[rows], rtol=1e-6, atol=1e-9)
            # ... and a wrong one (a side flipped, a row dropped, another row added) is not.
            wrong = [((right[0][0], -right[0][1]),) + right[1:], right[1:]]
            other = int(rng.choice(np.setdiff1d(np.arange(len(mpc._row_move)), rows)))
            wrong.append(right[:1] + ((other, int(rng.choice([-1, 1]))),))
            for guess in wrong:
                refused += _guess(sol, mpc, guess, frozen=frozen) is None
            checked += 1
    assert refused == 3 * checked


@pytest.mark.parametrize("config", ["mpc", "mpc_pred"])
def test_along_a_run_the_previous_active_set_solves_most_qps(model, params, config):
    kw = dict(CONFIGS[config])
    mpc = ConstrainedMPC(params, kw.pop("spec"), PAPER_QD, tau_max=TIGHT, **kw)
    _run(model, mpc, duration=1.5)
    solved = np.array([s == "solved" for s in mpc.log.status])
    by_guess = solved & (np.asarray(mpc.log.iterations) == 0)
    # (Each of these calls' solutions is checked against OSQP in the run test above.)
    assert solved.sum() > 100 and by_guess.sum() >= 0.9 * solved.sum()

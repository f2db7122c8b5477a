"""The nonlinear MPC: its model against the analytic dynamics and an ODE solve, and its loop."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from twolink_mj.control.nmpc import NMPCSpec, NonlinearMPC, forward_dynamics_expr, rk4_map
from twolink_mj.errors import ConfigError, Interrupted
from twolink_mj.plant import dynamics
from twolink_mj.plant.builder import build_plant
from twolink_mj.plant.torque_box import TorqueLimits
from twolink_mj.runs.config import PAPER_Q0, PAPER_QD
from twolink_mj.sim.closed_loop import simulate
from twolink_mj.sim.metrics import run_metrics
from twolink_mj.sim.trajectory import InitialState


def test_casadi_model_matches_the_analytic_forward_dynamics(params, rng):
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u", 2)
    f = ca.Function("f", [x, u], [forward_dynamics_expr(params, x, u)])
    for state, tau in zip(rng.uniform(-4, 4, (30, 4)), rng.uniform(-50, 50, (30, 2)), strict=True):
        xdot = np.asarray(f(state, tau)).ravel()
        acc = dynamics.forward_dynamics(params, state[:2], state[2:], tau)
        np.testing.assert_allclose(xdot, np.r_[state[2:], acc], rtol=1e-12, atol=1e-12)


def test_rk4_map_converges_to_a_tight_ode_solve(params):
    x0 = np.array([0.4, -1.0, 2.0, -1.5])
    tau = np.array([30.0, -8.0])

    def rhs(_t, x):
        return np.r_[x[2:], dynamics.forward_dynamics(params, x[:2], x[2:], tau)]

    exact = solve_ivp(rhs, (0.0, 0.05), x0, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
    errors = [
        np.abs(np.asarray(rk4_map(params, 0.05, n)(x0, tau)).ravel() - exact).max()
        for n in (1, 2, 4)
    ]
    assert errors[1] < 1e-4  # [rad, rad/s] over one 50 ms interval
    # Fourth order: halving the substep cuts the error by about 16.
    assert errors[0] / errors[1] > 10 and errors[1] / errors[2] > 10


@pytest.mark.parametrize("solver", ["ipopt", "fatrop", "sqp"])
def test_nmpc_converges_on_the_papers_maneuver_within_the_box(model, params, solver):
    # Slow by nature for IPOPT: the paper's whole maneuver, one NLP solve per 20 ms period.
    limit = 50.0
    plant = build_plant(limits=TorqueLimits((limit, limit)))
    nmpc = NonlinearMPC(params, PAPER_QD, spec=NMPCSpec(solver=solver), tau_max=limit)
    every = nmpc.spec.control_every(plant.opt.timestep)
    assert every == 20
    traj = simulate(
        plant, nmpc, InitialState(PAPER_Q0), duration=2.5, target=PAPER_QD, control_every=every
    )
    rec = nmpc.control_record()
    assert rec.n == (traj.n - 1) // every + 1
    assert rec.failures() == 0
    assert np.abs(traj.tau).max() <= limit + 1e-6
    assert np.abs(traj.tau_applied).max() <= limit + 1e-6
    assert rec.at_limit.any(axis=1).sum() >= 5
    metrics = run_metrics(traj)
    assert all(j.settling_time < 1.5 for j in metrics.joints)
    np.testing.assert_allclose(traj.q[-1], PAPER_QD, atol=1e-4)
    np.testing.assert_allclose(traj.qdot[-1], 0.0, atol=1e-3)


@pytest.mark.parametrize("solver", ["ipopt", "fatrop", "sqp"])
def test_a_solve_cut_short_reports_max_iter_and_falls_back_inside_the_box(params, solver):
    nmpc = NonlinearMPC(params, PAPER_QD, spec=NMPCSpec(max_iter=1, solver=solver), tau_max=20.0)
    tau1, tau2 = nmpc.control(0.0, *PAPER_Q0, 0.0, 0.0)
    assert nmpc.log.status == ["max_iter"] and nmpc.log.fallback == [True]
    assert abs(tau1) <= 20.0 and abs(tau2) <= 20.0


def test_fatrops_first_guess_is_a_rollout_of_f_inside_the_box(params, rng):
    limit = 20.0
    nmpc = NonlinearMPC(params, PAPER_QD, spec=NMPCSpec(solver="fatrop"), tau_max=limit)
    n = nmpc.spec.horizon
    f = rk4_map(params, nmpc.spec.step, nmpc.spec.substeps)  # CasADi's VM, not the compiled F
    for x0 in rng.uniform(-3.0, 3.0, (5, 4)):
        z = nmpc._initial_guess(x0)
        stages = z[:-4].reshape(n, 6)
        nodes = np.vstack((stages[:, :4], z[-4:]))
        np.testing.assert_array_equal(nodes[0], x0)
        assert np.abs(stages[:, 4:]).max() <= limit
        assert np.abs(stages[:, 4:]).max() == limit  # from these states the PD law saturates
        ends = np.array([np.asarray(f(nodes[k], stages[k, 4:])).ravel() for k in range(n)])
        np.testing.assert_allclose(nodes[1:], ends, rtol=0, atol=1e-12)  # no gaps


def test_fatrops_warm_start_is_the_plan_interpolated_one_period_on(params, rng):
    nmpc = NonlinearMPC(params, PAPER_QD, spec=NMPCSpec(solver="fatrop"), tau_max=20.0)
    s = nmpc.spec
    n = s.horizon
    z = rng.normal(size=6 * n + 4)
    nodes = np.vstack((z[:-4].reshape(n, 6)[:, :4], z[-4:]))
    taus = z[:-4].reshape(n, 6)[:, 4:]
    got = nmpc._warm_start(z)
    got_nodes = np.vstack((got[:-4].reshape(n, 6)[:, :4], got[-4:]))
    t = s.step * np.arange(n + 1)
    for i in range(4):  # np.interp holds the last value after the horizon
        expected = np.interp(t + s.period, t, nodes[:, i])
        np.testing.assert_allclose(got_nodes[:, i], expected, rtol=0, atol=1e-14)
    for i in range(2):
        expected = np.interp(t[:-1] + s.period, t[:-1], taus[:, i])
        np.testing.assert_allclose(got[:-4].reshape(n, 6)[:, 4 + i], expected, rtol=0, atol=1e-14)


def test_bad_specs_are_refused():
    with pytest.raises(ConfigError, match="whole multiple of the timestep"):
        NMPCSpec(period=0.0215).control_every(0.001)
    with pytest.raises(ConfigError, match="horizon"):
        NMPCSpec(horizon=0)
    with pytest.raises(ConfigError, match="weight r"):
        NMPCSpec(r=-1.0)
    with pytest.raises(ConfigError, match="solver"):
        NMPCSpec(solver="acados")


class _Twin:
    """Drives two NMPCs with the same measured states; applies the first one's torque."""

    def __init__(self, first: NonlinearMPC, second: NonlinearMPC) -> None:
        self.first, self.second = first, second
        self.gaps: list[float] = []

    def reset(self, t0, q, qdot):
        self.first.reset(t0, q, qdot)
        self.second.reset(t0, q, qdot)

    def control(self, t, q1, q2, w1, w2):
        tau = self.first.control(t, q1, q2, w1, w2)
        other = self.second.control(t, q1, q2, w1, w2)
        self.gaps.append(float(np.max(np.abs(np.subtract(tau, other)))))
        return tau


def test_fatrop_solves_the_same_nlp_as_ipopt_at_every_call_of_a_run(model, params):
    # Both interior-point solvers to 1e-12: where a torque bound is active with a vanishing
    # multiplier (degenerate), a looser tol leaves each iterate up to 1e-2 N m inside the bound,
    # a difference of the solvers' stopping points, not of the NLP.
    limit = 50.0
    plant = build_plant(limits=TorqueLimits((limit, limit)))
    spec = NMPCSpec(tol=1e-12, max_iter=200, solver="ipopt")
    fatrop = NonlinearMPC(
        params, PAPER_QD, spec=NMPCSpec(**{**spec.as_dict(), "solver": "fatrop"}), tau_max=limit
    )
    ipopt = NonlinearMPC(params, PAPER_QD, spec=spec, tau_max=limit)
    twin = _Twin(fatrop, ipopt)
    simulate(plant, twin, InitialState(PAPER_Q0), duration=1.0, target=PAPER_QD, control_every=20)
    assert fatrop.control_record().failures() == 0 and ipopt.control_record().failures() == 0
    assert fatrop.control_record().at_limit.any(axis=1).sum() >= 10  # the box is active
    assert len(twin.gaps) == 51
    assert max(twin.gaps) <= 1e-6  # [N m], the first move of every call


class _SolveInterruptedAt:
    """The real solve, whose k-th call returns as CPython reports a Ctrl-C that lands while C
    code runs (issue 18): a SystemError with the interrupt as its cause."""

    def __init__(self, solve, k: int) -> None:
        self.solve, self.k, self.calls = solve, k, 0

    def __call__(self):
        stats = self.solve()
        self.calls += 1
        if self.calls == self.k:
            raise SystemError(
                "<built-in function _function_buffer_eval> returned a result with an exception set"
            ) from KeyboardInterrupt()
        return stats


@pytest.mark.parametrize("solver", ["ipopt", "fatrop"])
def test_a_ctrl_c_inside_the_solvers_c_call_is_an_interrupt_with_the_partial_run(
    model, params, solver
):
    nmpc = NonlinearMPC(params, PAPER_QD, spec=NMPCSpec(solver=solver), tau_max=50.0)
    nmpc._nlp_io.solve = _SolveInterruptedAt(nmpc._nlp_io.solve, k=4)
    with pytest.raises(Interrupted) as info:
        simulate(
            model, nmpc, InitialState(PAPER_Q0), duration=1.0, target=PAPER_QD, control_every=20
        )
    traj = info.value.trajectory
    assert not traj.complete
    assert 3 * 20 <= traj.n <= 4 * 20  # three calls held for 20 steps each, then the 4th
    assert nmpc.log.status == ["solved"] * 3


@pytest.mark.parametrize("period", [0.05, 0.02])
def test_fatrop_starts_from_the_plan_moved_on_by_one_period(params, rng, period):
    n = 5
    spec = NMPCSpec(horizon=n, step=0.05, period=period, solver="fatrop")
    nmpc = NonlinearMPC(params, PAPER_QD, spec=spec, tau_max=50.0)
    z = rng.normal(size=6 * n + 4)
    x = np.vstack((z[:-4].reshape(n, 6)[:, :4], z[-4:]))  # nodes 0..N
    u = z[:-4].reshape(n, 6)[:, 4:]
    shifted = nmpc._warm_start(z)
    a = period / 0.05  # the fraction of an interval that a period moves on
    x_next = np.vstack(((1 - a) * x[:-1] + a * x[1:], x[-1]))  # held after the horizon
    u_next = np.vstack(((1 - a) * u[:-1] + a * u[1:], u[-1]))
    np.testing.assert_allclose(shifted[:-4].reshape(n, 6)[:, :4], x_next[:-1], rtol=0, atol=1e-14)
    np.testing.assert_allclose(shifted[:-4].reshape(n, 6)[:, 4:], u_next, rtol=0, atol=1e-14)
    np.testing.assert_allclose(shifted[-4:], x[-1], rtol=0, atol=1e-14)
    # IPOPT keeps its previous solution (and multipliers) as they are.
    ipopt = NonlinearMPC(params, PAPER_QD, spec=NMPCSpec(horizon=n, solver="ipopt"), tau_max=50.0)
    np.testing.assert_array_equal(ipopt._warm_start(z), z)

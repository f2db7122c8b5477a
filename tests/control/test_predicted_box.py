"""The predicted torque box: M and b along the plan, and the certificate that skips them."""

from __future__ import annotations

import numpy as np

from twolink_mj.control.mpc_problem import CondensedProblem
from twolink_mj.control.predicted_box import PredictedBox
from twolink_mj.experiments.catalog.controllers import DEFAULT_MPC
from twolink_mj.plant import dynamics
from twolink_mj.runs.config import PAPER_QD

TAU_MAX = (50.0, 40.0)  # [N m]


def _states(problem, e, w, plan):
    """(q [rad], q̇ [rad/s]) at steps 0..N-1 of the plan's prediction, each (N, 2)."""
    steps = []
    for j in range(2):
        x = problem.predict(np.array((e[j], w[j])), np.asarray(plan)[j::2])
        steps.append(np.vstack(((e[j], w[j]), x[:-1])))
    q = np.column_stack((steps[0][:, 0], steps[1][:, 0])) + PAPER_QD
    return q, np.column_stack((steps[0][:, 1], steps[1][:, 1]))


def _affine_rows(params, problem, e, w, plan, direction, shift):
    """τ_k = s α_k + β_k for moves z = s direction, from the batched dynamics; each (N, 2)."""
    n, nu = problem.spec.horizon, problem.spec.control_horizon
    q, qdot = _states(problem, e, w, plan)
    m = dynamics.mass_matrix(params, q)
    b = dynamics.coriolis(params, q, qdot) + dynamics.gravity(params, q)
    move = np.minimum(np.arange(n), nu - 1)
    alpha = np.einsum("kij,kj->ki", m, np.reshape(direction, (nu, 2))[move])
    return alpha, b - m @ shift


def test_the_certificate_never_passes_moves_that_leave_the_box(params):
    problem = CondensedProblem.build(DEFAULT_MPC)
    box = PredictedBox(params, problem)
    terms = dynamics.float_terms(params)
    limit = np.array(TAU_MAX)
    rng = np.random.default_rng(7)
    passed_inside = 0
    for trial in range(3000):
        # From rest-like states (where it is meant to pass) to fast ones (where it must not lie).
        scale = 10.0 ** rng.uniform(-6, 0.5)
        e, w = rng.uniform(-0.5, 0.5, 2) * scale, rng.uniform(-3.0, 3.0, 2) * scale
        plan = rng.uniform(-20.0, 20.0, 6) * scale
        shift = rng.uniform(-2.0, 2.0, 2) if trial % 2 else np.zeros(2)
        direction = rng.uniform(-1.0, 1.0, 6)
        alpha, beta = _affine_rows(params, problem, e, w, plan, direction, shift)
        if np.any(np.abs(beta) >= limit):
            continue
        # The scale s* at which the first row reaches its limit, exactly (rows are affine in s).
        crossing = np.where(alpha > 0, (limit - beta) / alpha, (-limit - beta) / alpha)
        s_star = float(np.min(crossing[alpha != 0]))
        t0 = terms(e[0] + PAPER_QD[0], e[1] + PAPER_QD[1], w[0], w[1])
        for s, outside in ((s_star * (1 + 1e-7), True), (s_star * (1 - 1e-3), False)):
            z = (s * direction).tolist()
            said = box.certainly_inside(t0, z, w[0], w[1], plan.tolist(), TAU_MAX, tuple(shift))
            if outside:
                assert not said, trial  # a row is past its limit by 1e-7 of the way there
            else:
                passed_inside += said
    # Not vacuous: within 0.1 % of the limit, near rest, it still certifies.
    assert passed_inside > 500


def test_mass_and_bias_are_the_batched_dynamics_along_the_plan(params):
    problem = CondensedProblem.build(DEFAULT_MPC)
    box = PredictedBox(params, problem)
    rng = np.random.default_rng(8)
    n = DEFAULT_MPC.horizon
    for _ in range(50):
        e, w, plan = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2), rng.uniform(-30, 30, 6)
        mass, bias = box.mass_and_bias(e[0] + PAPER_QD[0], w[0], e[1] + PAPER_QD[1], w[1], plan)
        q, qdot = _states(problem, e, w, plan)
        m = dynamics.mass_matrix(params, q)
        np.testing.assert_allclose(mass[:n], m[:, 0, 0], rtol=1e-13)
        np.testing.assert_allclose(mass[n : 2 * n], m[:, 0, 1], rtol=1e-13)
        np.testing.assert_allclose(mass[2 * n :], m[:, 1, 0], rtol=1e-13)
        b = dynamics.coriolis(params, q, qdot) + dynamics.gravity(params, q)
        np.testing.assert_allclose(bias, b.reshape(-1), rtol=1e-12, atol=1e-12)

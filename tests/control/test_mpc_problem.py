"""The condensed N-step problem against the paper's closed form and a direct least squares."""

from __future__ import annotations

import numpy as np
import pytest

from twolink_mj.control.design import design_from_horizon, design_from_spec
from twolink_mj.control.mpc_problem import CondensedProblem, MPCSpec, prediction_matrices
from twolink_mj.control.mpc_qp import ConstrainedMPC
from twolink_mj.control.paper_mpc import FeedbackLinearizedMPC
from twolink_mj.errors import ConfigError
from twolink_mj.runs.config import PAPER_QD

DESIGNS = [
    design_from_spec(4.0),  # the paper's chosen design: rho = 0 exactly
    design_from_spec(8.0, 0.9),
    design_from_horizon(0.35, 1.14e-9),  # Table I as printed
    design_from_horizon(0.2, 0.05),
]


@pytest.mark.parametrize("design", DESIGNS, ids=lambda d: f"h={d.h:.3g},rho={d.rho:.3g}")
def test_one_step_problem_has_the_papers_gains(design):
    k1, k2, k3 = CondensedProblem.build(MPCSpec.paper(design)).first_move_gains()
    assert k1 == pytest.approx(design.k1, rel=1e-12, abs=0)
    assert k2 == pytest.approx(design.k2, rel=1e-12, abs=0)
    assert k3 == pytest.approx(design.k3, rel=1e-12, abs=0)


@pytest.mark.parametrize("design", DESIGNS, ids=lambda d: f"h={d.h:.3g},rho={d.rho:.3g}")
def test_unconstrained_one_step_mpc_equals_the_papers_law(params, rng, design):
    paper = FeedbackLinearizedMPC(params, (design, design), PAPER_QD)
    mpc = ConstrainedMPC(params, MPCSpec.paper(design), PAPER_QD)
    for q1, q2, w1, w2 in rng.uniform(-4, 4, (200, 4)):
        ours = np.array(mpc.control(0.0, q1, q2, w1, w2))
        theirs = np.array(paper.control(0.0, q1, q2, w1, w2))
        np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=1e-12 * np.abs(theirs).max())
    assert set(mpc.log.status) == {"inactive"}


def test_prediction_matrices_match_the_exact_double_integrator(rng):
    spec = MPCSpec(horizon=7, control_horizon=3, step=0.1)
    sx, su = prediction_matrices(spec)
    xi = rng.normal(size=2)
    moves = rng.normal(size=3)
    # Integrate θ̈ = v exactly, one step at a time, the last move held.
    theta, rate, d = xi[0], xi[1], spec.step
    for k in range(spec.horizon):
        v = moves[min(k, 2)]
        theta, rate = theta + d * rate + 0.5 * d * d * v, rate + d * v
        np.testing.assert_allclose(
            (sx @ xi + su @ moves)[2 * k : 2 * k + 2], (theta, rate), rtol=1e-13
        )


def test_condensed_cost_and_optimum_match_a_direct_least_squares(rng):
    spec = MPCSpec(
        horizon=12, control_horizon=4, step=0.05, q_e=1.0, q_d=0.1, p_e=5.0, p_d=0.5, r=1e-3
    )
    prob = CondensedProblem.build(spec)
    xi1, xi2 = rng.normal(size=2), rng.normal(size=2)
    # J(z) - J(0) = ½ zᵀ P z + qᵀ z for any z: the QP is the cost, not a multiple of it.
    q = prob.gradient(xi1, xi2)
    for _ in range(5):
        z = rng.normal(size=prob.n_moves)
        lhs = prob.cost(xi1, xi2, z) - prob.cost(xi1, xi2, np.zeros_like(z))
        assert lhs == pytest.approx(0.5 * z @ prob.qp_hessian @ z + q @ z, rel=1e-10)
    # The unconstrained optimum per joint: least squares on the weighted residuals.
    w = np.sqrt(np.r_[np.tile((spec.q_e, spec.q_d), spec.horizon - 1), spec.p_e, spec.p_d])
    z_opt = prob.unconstrained(xi1, xi2)
    for j, xi in enumerate((xi1, xi2)):
        a = np.vstack((w[:, None] * prob.su, np.sqrt(spec.r) * np.eye(4)))
        b = np.r_[-w * (prob.sx @ xi), np.zeros(4)]
        np.testing.assert_allclose(z_opt[j::2], np.linalg.lstsq(a, b, rcond=None)[0], rtol=1e-9)


def test_bad_specs_are_refused():
    with pytest.raises(ConfigError, match="Nu = 5 must be <= the prediction horizon N = 3"):
        MPCSpec(horizon=3, control_horizon=5, step=0.1)
    with pytest.raises(ConfigError, match="horizon"):
        MPCSpec(horizon=0, control_horizon=1, step=0.1)
    with pytest.raises(ConfigError, match="step"):
        MPCSpec(horizon=2, control_horizon=1, step=-0.1)
    with pytest.raises(ConfigError, match="r"):
        MPCSpec(horizon=2, control_horizon=1, step=0.1, r=-1.0)
    with pytest.raises(ConfigError, match="singular"):
        CondensedProblem.build(MPCSpec(horizon=3, control_horizon=3, step=0.1, p_e=0.0))

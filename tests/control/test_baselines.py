"""Baselines: LQ gains against SciPy's Riccati solver, the laws against the paper's controller."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

from twolink_mj.control.baselines import (
    computed_torque_pd,
    lq_controller,
    lq_gains,
    one_step_clipped,
)
from twolink_mj.control.paper_mpc import FeedbackLinearizedMPC
from twolink_mj.errors import ConfigError
from twolink_mj.plant import dynamics
from twolink_mj.runs.config import PAPER_QD, paper_joints


@pytest.mark.parametrize("q_e, q_d, r", [(1.0, 1 / 16, 1 / 256), (2.0, 0.0, 0.1), (1.0, 3.0, 0.01)])
def test_lq_gains_solve_the_riccati_equation(q_e, q_d, r):
    a = np.array([[0.0, 1.0], [0.0, 0.0]])
    b = np.array([[0.0], [1.0]])
    p = solve_continuous_are(a, b, np.diag([q_e, q_d]), np.array([[r]]))
    k = (b.T @ p / r).ravel()
    k1, k2, k3 = lq_gains(q_e, q_d, r)
    assert (k1, k2) == pytest.approx(tuple(k), rel=1e-10)
    assert k3 == k1


def test_unclipped_one_step_equals_the_papers_controller(params, rng):
    ours = one_step_clipped(params, paper_joints(), PAPER_QD)
    paper = FeedbackLinearizedMPC(params, paper_joints(), PAPER_QD)
    for state in rng.uniform(-3, 3, (50, 4)):
        assert ours.control(0.0, *state) == pytest.approx(
            paper.control(0.0, *state), rel=1e-14, abs=1e-12
        )


def test_clipping_keeps_the_box_and_reports_the_v_it_realizes(params, rng):
    limit = (40.0, 15.0)
    ctrl = lq_controller(params, PAPER_QD, tau_max=limit)
    free = lq_controller(params, PAPER_QD)
    clipped = 0
    for q1, q2, w1, w2 in rng.uniform(-3, 3, (200, 4)):
        tau1, tau2, v1, v2 = ctrl.control(0.0, q1, q2, w1, w2)
        f1, f2, _, _ = free.control(0.0, q1, q2, w1, w2)
        assert abs(tau1) <= limit[0] and abs(tau2) <= limit[1]
        assert tau1 == pytest.approx(np.clip(f1, -limit[0], limit[0]), abs=1e-12)
        assert tau2 == pytest.approx(np.clip(f2, -limit[1], limit[1]), abs=1e-12)
        # τ = M v + C + G with the reported v, by the batched dynamics.
        tau = dynamics.inverse_dynamics(params, [q1, q2], [w1, w2], [v1, v2])
        np.testing.assert_allclose(tau, (tau1, tau2), atol=1e-9)
        clipped += abs(f1) > limit[0] or abs(f2) > limit[1]
    rec = ctrl.control_record()
    assert rec.n == 200 and set(rec.status) == {"law"}
    assert rec.at_limit.any(axis=1).sum() == clipped > 0


def test_computed_torque_pd_is_critically_damped_by_default(params):
    (k1, k2, k3), _ = computed_torque_pd(params, PAPER_QD).gains
    assert k1 == k3 == 16.0
    assert k2 / (2 * math.sqrt(k1)) == pytest.approx(1.0)


def test_bad_gains_are_refused(params):
    with pytest.raises(ConfigError, match="LQ r"):
        lq_controller(params, PAPER_QD, r=0.0)
    with pytest.raises(ConfigError, match="PD w"):
        computed_torque_pd(params, PAPER_QD, w=-1.0)

"""The float fast path of the controller against the batched dynamics."""

from __future__ import annotations

import numpy as np
import pytest

from twolink_mj.control.design import design_from_spec
from twolink_mj.control.paper_mpc import FeedbackLinearizedMPC
from twolink_mj.errors import ConfigError
from twolink_mj.plant import dynamics


@pytest.mark.parametrize("variant", ["lagrangian", "printed"])
def test_float_path_equals_batched_inverse_dynamics(params, rng, variant):
    ctrl = FeedbackLinearizedMPC(
        params, (design_from_spec(4.0), design_from_spec(7.0, 0.9)), (0.4, -1.1), variant
    )
    q = rng.uniform(-np.pi, np.pi, (300, 2))
    qdot = rng.uniform(-5, 5, (300, 2))
    out = np.array([ctrl.control(0.0, *q[i], *qdot[i]) for i in range(len(q))])
    j1, j2 = ctrl.joints
    v = np.stack(
        [
            j1.k3 * 0.4 - j1.k1 * q[:, 0] - j1.k2 * qdot[:, 0],
            j2.k3 * -1.1 - j2.k1 * q[:, 1] - j2.k2 * qdot[:, 1],
        ],
        -1,
    )
    np.testing.assert_allclose(out[:, 2:], v, rtol=1e-14, atol=1e-12)
    tau = dynamics.inverse_dynamics(params, q, qdot, v, variant)
    np.testing.assert_allclose(out[:, :2], tau, rtol=1e-12, atol=1e-10)
    torque_only = np.array([ctrl.linearizing_torque(*q[i], *qdot[i], *v[i]) for i in range(len(q))])
    np.testing.assert_allclose(torque_only, tau, rtol=1e-12, atol=1e-10)
    # The linearized plant: M⁻¹(τ - C - G) = v.
    np.testing.assert_allclose(
        dynamics.forward_dynamics(params, q, qdot, out[:, :2], variant), v, atol=1e-9
    )


def test_bad_controller_inputs(params):
    d = design_from_spec(4.0)
    with pytest.raises(ConfigError, match="q_target"):
        FeedbackLinearizedMPC(params, (d, d), (float("nan"), 0.0))
    with pytest.raises(ConfigError, match="coriolis"):
        FeedbackLinearizedMPC(params, (d, d), (0.0, 0.0), "wrong")

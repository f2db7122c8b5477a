"""Metrics against closed-form second-order step responses."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from twolink_mj.control.design import design_from_spec
from twolink_mj.errors import ConfigError
from twolink_mj.sim.linear_reference import continuous_response
from twolink_mj.sim.metrics import joint_metrics, run_metrics, settling_time
from twolink_mj.sim.trajectory import Trajectory


def _trajectory(q0, qd, w0=4.0, duration=6.0, dt=1e-4):
    joints = (design_from_spec(w0),) * 2
    t = np.arange(round(duration / dt) + 1) * dt
    q, qdot = continuous_response(joints, qd, q0, (0, 0), t)
    z = np.zeros_like(q)
    return Trajectory(
        t=t,
        q=q,
        qdot=qdot,
        v=z,
        tau=np.sin(q),
        tau_applied=np.sin(q),
        q_target=np.tile(qd, (len(t), 1)),
        elbow=z,
        tip=z,
        timestep=dt,
    )


def test_overshoot_is_the_closed_form_percentage():
    traj = _trajectory((math.pi / 2, -math.pi / 2), (-math.pi / 2, math.pi / 2))
    m = run_metrics(traj)
    zeta = math.sqrt(2) / 2
    expected_pct = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    for j in m.joints:
        assert j.overshoot_pct == pytest.approx(expected_pct, rel=1e-6)
        assert j.overshoot == pytest.approx(math.pi * expected_pct / 100, rel=1e-6)


def test_settling_time_against_the_envelope_crossing():
    traj = _trajectory((0.0, 0.0), (1.0, 1.0), dt=1e-5, duration=3.0)
    ts = joint_metrics(traj, 0).settling_time
    w0, z = 4.0, math.sqrt(2) / 2
    wd = w0 * math.sqrt(1 - z * z)

    def err(t):
        return math.exp(-z * w0 * t) * (
            math.cos(wd * t) + z / math.sqrt(1 - z * z) * math.sin(wd * t)
        )

    # The overshoot (4.3 %) stays inside the ±5 % band, so the response settles when it first
    # enters the band on its way up: the root of err(t) = 0.05.
    assert abs(err(math.pi / wd)) < 0.05
    hi = brentq(lambda t: err(t) - 0.05, 0.1, 0.8, xtol=1e-12)
    assert ts == pytest.approx(hi, abs=2e-5)


def test_band_reference_is_selectable():
    traj = _trajectory((math.pi / 2, -math.pi / 2), (-math.pi / 2, math.pi / 2))
    step = joint_metrics(traj, 0, reference="step")
    final = joint_metrics(traj, 0, reference="final")
    assert step.band_halfwidth == pytest.approx(0.05 * math.pi)
    assert final.band_halfwidth == pytest.approx(0.05 * math.pi / 2)
    assert final.settling_time > step.settling_time


def test_iae_final_error_and_torque_range():
    traj = _trajectory((0.0, 0.0), (1.0, 1.0))
    m = joint_metrics(traj, 1)
    # ∫|e| for a unit step of the ζ = √2/2, w0 = 4 loop, by direct quadrature on the samples.
    assert m.iae == pytest.approx(np.trapezoid(np.abs(1 - traj.q[:, 1]), traj.t), rel=1e-12)
    assert abs(m.final_error) < 1e-6
    assert m.tau_min == pytest.approx(0.0) and m.tau_max == pytest.approx(
        np.sin(traj.q[:, 1]).max()
    )


def test_unsettled_run_reports_nan():
    assert math.isnan(settling_time(np.arange(3.0), np.array([0, 0, 0.0]), 1.0, 0.1))
    with pytest.raises(ConfigError, match="band reference"):
        joint_metrics(_trajectory((0, 0), (1, 1), duration=0.1), 0, reference="peak")

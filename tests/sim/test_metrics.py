"""Metrics against closed-form step responses (second-order, exponential, constant offset)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from twolink_mj.control.design import design_from_spec
from twolink_mj.control.saturation import AT_LIMIT_TOL
from twolink_mj.errors import ConfigError
from twolink_mj.plant.torque_box import TorqueLimits
from twolink_mj.runs.config import RunConfig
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


def _synthetic(t, q, qd, tau=None, complete=True):
    """A trajectory with the given angles (n, 2), target (2,) and applied torque (n, 2)."""
    z = np.zeros_like(q)
    tau = z if tau is None else tau
    return Trajectory(
        t=t,
        q=q,
        qdot=z,
        v=None,
        tau=tau,
        tau_applied=tau,
        q_target=np.tile(qd, (len(t), 1)),
        elbow=z,
        tip=z,
        timestep=float(t[1] - t[0]),
        complete=complete,
    )


DT = 1e-3
T_GRID = np.arange(10001) * DT  # 10 s, 10001 rows: the last 10 % is the last 1001 rows


def test_exponential_approach_settles_at_t_ln20_with_the_geometric_mean_offset():
    # θ = θd - A e^{-t/T}: |e| <= 0.05 A from t = T ln 20 on.
    a, tc, qd = 2.0, 0.5, 1.0
    y = qd - a * np.exp(-T_GRID / tc)
    traj = _synthetic(T_GRID, np.column_stack([y, y]), (qd, qd))
    j = joint_metrics(traj, 0)
    assert j.settled and j.band_halfwidth == pytest.approx(0.05 * a)
    # The first sample at or after T ln 20 (np.exp rounding can move it by one sample).
    assert j.settling_time == pytest.approx(tc * math.log(20), abs=DT)
    # offset: mean of A e^{-t_k/T} over the last k = 1001 rows, a geometric series.
    k, r = 1001, math.exp(-DT / tc)
    t_first = T_GRID[-k]
    expected = a * math.exp(-t_first / tc) * (1 - r**k) / (k * (1 - r))
    assert j.offset == pytest.approx(expected, rel=1e-9)
    assert j.final_error == pytest.approx(a * math.exp(-10.0 / tc), rel=1e-9)


def test_constant_offset_inside_the_band_is_settled_and_reported():
    # A step of π with ±5 % of the step (0.157 rad): θ stops 0.15 rad short and "settles".
    tc, off, qd = 0.1, 0.15, math.pi
    e = off + (qd - off) * np.exp(-T_GRID / tc)
    y = qd - e
    traj = _synthetic(T_GRID, np.column_stack([y, y]), (qd, qd))
    j = joint_metrics(traj, 1)
    assert j.band_halfwidth == pytest.approx(0.05 * math.pi) and j.band_halfwidth > off
    assert j.settled
    assert j.settling_time == pytest.approx(
        tc * math.log((qd - off) / (0.05 * math.pi - off)), abs=DT
    )
    # e^{-90} is far below one ulp of 0.15 over the last 10 %.
    assert j.offset == pytest.approx(off, abs=1e-15)
    assert j.final_error == pytest.approx(off, abs=1e-15)


def test_response_that_leaves_the_band_at_the_end_is_not_settled():
    # Inside the band (e = 0.01) until t = 9.5 s, then a ramp to e = 0.01 + 0.2 at 10 s.
    qd = 1.0
    e = np.where(T_GRID < 9.5, 0.01, 0.01 + 0.4 * (T_GRID - 9.5))
    y = qd - e
    traj = _synthetic(T_GRID, np.column_stack([y, y]), (qd, qd))
    j = joint_metrics(traj, 0)
    assert not j.settled and math.isnan(j.settling_time)
    # Last 1001 rows: t = 9.0 ... 10.0; 500 rows at 0.01, then 0.01 + 0.4 (t - 9.5) for 501.
    ramp = 0.4 * DT * np.arange(1, 501).sum()
    assert j.offset == pytest.approx(0.01 + ramp / 1001, rel=1e-9)


def test_time_at_limit_and_peak_tau_against_the_rows_at_the_limit():
    # τ1 = +100 from t = 2 s to 3 s, -100 from 5 s to 5.5 s, 60 elsewhere; τ2 = 50 - 1e-10
    # (at its limit of 50 within the tolerance) from 1 s to 1.25 s, 49.999 otherwise.
    limits = TorqueLimits((100.0, 50.0))
    tau = np.column_stack([np.full(T_GRID.shape, 60.0), np.full(T_GRID.shape, 49.999)])
    tau[2000:3000, 0] = 100.0
    tau[5000:5500, 0] = -100.0
    tau[1000:1250, 1] = 50.0 - 0.1 * AT_LIMIT_TOL
    tau[-1, 0] = 100.0  # the last row starts no step: it counts no time
    q = np.zeros((len(T_GRID), 2))
    traj = _synthetic(T_GRID, q, (1.0, 1.0), tau=tau)
    m = run_metrics(traj, limits=limits)
    j1, j2 = m.joints
    assert j1.time_at_limit == pytest.approx(1.0 + 0.5, abs=1e-12)
    assert j2.time_at_limit == pytest.approx(0.25, abs=1e-12)
    assert j1.peak_tau == 100.0 and j2.peak_tau == 50.0 - 0.1 * AT_LIMIT_TOL
    # Without a limit there is no time at it; the peak stays.
    free = run_metrics(traj)
    assert free.joints[0].time_at_limit == 0.0 and free.joints[0].peak_tau == 100.0
    # A torque 1e-6 N m short of the limit is not at it.
    tau[:, 1] = 50.0 - 1e-6
    short = run_metrics(_synthetic(T_GRID, q, (1.0, 1.0), tau=tau), limits=limits)
    assert short.joints[1].time_at_limit == 0.0


def test_diverged_is_stated_by_the_caller_and_reaches_the_json():
    y = np.linspace(0.0, 1.0, 101)
    t = np.arange(101) * 0.01
    cut = _synthetic(t, np.column_stack([y, y]), (1.0, 1.0), complete=False)
    m = run_metrics(cut, diverged=True)
    assert m.diverged and not m.complete
    assert not run_metrics(cut).diverged  # e.g. an interrupt
    d = m.as_dict()
    assert d["diverged"] is True and d["complete"] is False
    assert d["joint1"]["settled"] is True and isinstance(d["joint1"]["offset"], float)
    assert d["joint1"]["time_at_limit"] == 0.0 and d["joint1"]["peak_tau"] == 0.0
    with pytest.raises(ConfigError, match="diverged"):
        run_metrics(_synthetic(t, np.column_stack([y, y]), (1.0, 1.0)), diverged=True)


def test_unsettled_run_has_none_in_json():
    e = np.full(T_GRID.shape, 0.5)
    traj = _synthetic(T_GRID, np.column_stack([1.0 - e, 1.0 - e]), (1.0, 1.0))
    d = run_metrics(traj).as_dict()
    assert d["joint2"]["settling_time"] is None and d["joint2"]["settled"] is False
    assert d["joint2"]["offset"] == pytest.approx(0.5)


def test_default_run_ends_without_offset(model):
    traj = RunConfig().simulate(model)
    for i, j in enumerate(run_metrics(traj).joints):
        assert j.settled
        assert abs(j.offset) < 1e-3 and abs(j.final_error) < 1e-3
        assert j.peak_tau == np.abs(traj.tau_applied[:, i]).max()


def _hunting_of(q: np.ndarray, dt: float) -> list[bool]:
    from twolink_mj.sim.metrics import hunting

    qdot = np.gradient(q, dt, axis=0)
    return [hunting(q[:, j], qdot[:, j]) for j in range(2)]


def test_hunting_is_a_sustained_cycle_not_a_decaying_transient_or_jitter():
    dt = 1e-3
    t = np.arange(0.0, 40.0, dt)
    target = np.array([1.0, -1.0])
    # A 10 s stick-slip-like cycle of 5 mrad amplitude about the target: hunting.
    cycle = target + 5e-3 * np.column_stack(
        [np.sin(2 * np.pi * t / 10), np.cos(2 * np.pi * t / 10)]
    )
    assert _hunting_of(cycle, dt) == [True, True]
    # An oscillation decaying (ζ w = 0.15 1/s), still swinging 10 mrad at the end: a transient,
    # not hunting (it shrinks by 4.5x between its first and last swing of the last half).
    decaying = target + 0.5 * np.exp(-0.15 * t)[:, None] * np.column_stack(
        [np.sin(2 * np.pi * t / 2), np.cos(2 * np.pi * t / 2)]
    )
    assert _hunting_of(decaying, dt) == [False, False]
    # Jitter far below the amplitude (sensor-noise-driven), and a monotone creep: not hunting.
    rng = np.random.default_rng(0)
    jitter = target + 1e-5 * rng.standard_normal((t.size, 2))
    assert _hunting_of(jitter, dt) == [False, False]
    creep = target + 0.1 * np.exp(-t)[:, None] * np.ones((1, 2))
    assert _hunting_of(creep, dt) == [False, False]
    # A slow arrival: a small wobble, then the big swing into the target within the last half.
    arrival = np.tile(target, (t.size, 1))
    arrival[: t.size // 2 + 2000] += 0.6
    arrival[t.size // 2 + 1000 : t.size // 2 + 1500] += 8e-3
    assert _hunting_of(arrival, dt) == [False, False]


def test_a_hunting_joint_in_the_band_is_not_settled():
    t = np.arange(0.0, 40.0, 1e-3)
    q = np.column_stack([-1.0 + 5e-3 * np.sin(2 * np.pi * t / 10), np.full(t.size, 0.5)])
    q[:100] = [0.0, 0.0]  # start away, so there is a step and a band
    traj = Trajectory(
        t=t, q=q, qdot=np.gradient(q, 1e-3, axis=0), tau=np.zeros_like(q),
        tau_applied=np.zeros_like(q), q_target=np.tile([-1.0, 0.5], (t.size, 1)),
        elbow=np.zeros_like(q), tip=np.zeros_like(q), v=None, timestep=1e-3,
        control_every=1, complete=True,
    )  # fmt: skip
    j1, j2 = run_metrics(traj).joints
    assert np.isfinite(j1.settling_time) and j1.hunting and not j1.settled
    assert not j2.hunting and j2.settled


def test_drift_rate_is_the_mean_rate_over_the_offset_rows():
    from twolink_mj.sim.metrics import drift_rate, steady_offset

    t = np.arange(1001) * 0.01  # 10 s
    x = 0.3 + 2e-3 * t + 1e-4 * np.sin(40 * t)
    # The last 10 % is rows 900..1000 (101 rows, ceil(0.1 n)), t = 9.00 .. 10.00 s.
    expected = (x[-1] - x[900]) / (t[-1] - t[900])
    assert drift_rate(t, x) == pytest.approx(expected, rel=1e-12)
    assert steady_offset(x) == pytest.approx(np.mean(x[900:]), rel=1e-12)
    assert np.isnan(drift_rate(t[:1], x[:1]))

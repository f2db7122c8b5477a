"""Tracking controllers against independent sources: a DOP853 solve of the sampled loop, the
error dynamics' closed form, the O(dt) hold error, and the MPC's preview under a torque limit."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from twolink_mj.control.design import design_from_spec
from twolink_mj.control.mpc_qp import ConstrainedMPC
from twolink_mj.control.nmpc import NMPCSpec
from twolink_mj.control.reference import QuinticReference, SineReference, StepReference, start_state
from twolink_mj.control.tracking import (
    PreviewMPC,
    ct_pd_tracking,
    lq_tracking,
    one_step_tracking,
)
from twolink_mj.control.tracking_nmpc import TrackingNMPC
from twolink_mj.experiments.catalog.controllers import DEFAULT_MPC
from twolink_mj.plant import dynamics
from twolink_mj.plant.builder import build_plant
from twolink_mj.plant.mjcf import load_model
from twolink_mj.plant.torque_box import TorqueLimits
from twolink_mj.runs.config import PAPER_Q0, PAPER_QD, paper_joints
from twolink_mj.sim.closed_loop import simulate
from twolink_mj.sim.metrics import tracking_metrics
from twolink_mj.sim.trajectory import InitialState

CLASSIC = SineReference.classic()
# The fast quintic move of `twolink compare`: the paper's maneuver in 0.8 s, about 100 N m.
FAST = QuinticReference(PAPER_Q0, PAPER_QD, 0.8)


def _rms(traj, transient: float = 0.0) -> float:
    """RMS over both joints of θd - θ after ``transient`` [rad]."""
    m = tracking_metrics(traj, transient=transient)
    return math.sqrt(0.5 * (m.rms[0] ** 2 + m.rms[1] ** 2))


def test_mujoco_run_is_the_dop853_solution_of_the_sampled_loop(model, params):
    ctrl = one_step_tracking(params, paper_joints(), CLASSIC)
    q0, w0 = (0.2, -0.1), (0.0, 0.3)  # off the reference: the transient counts too
    traj = simulate(model, ctrl, InitialState(q0, w0), duration=0.5, target=CLASSIC)
    ctrl.reset(0.0, q0, w0)
    dt = model.opt.timestep
    x = np.array([*q0, *w0])
    ref = [x[:2].copy()]
    for k in range(traj.n - 1):
        tau = np.array(ctrl.control(k * dt, *x))[:2]

        def rhs(_t, y, tau=tau):
            return np.concatenate([y[2:], dynamics.forward_dynamics(params, y[:2], y[2:], tau)])

        x = solve_ivp(rhs, (0.0, dt), x, method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
        ref.append(x[:2].copy())
    assert np.abs(traj.q - np.array(ref)).max() <= 1e-8
    np.testing.assert_array_equal(traj.q_target, CLASSIC.sample(traj.t)[0])


def test_continuous_law_gives_the_linear_error_dynamics(params):
    """τ = M v + C + G with v = θ̈d + k2 ė + k1 e in continuous time: ë + k2 ė + k1 e = 0."""
    ctrl = one_step_tracking(params, paper_joints(), CLASSIC)
    e0, edot0 = np.array([0.3, -0.2]), np.array([-0.5, 0.4])  # e = θd - θ

    def rhs(t, y):
        tau = ctrl.control(t, *y)[:2]
        return np.concatenate([y[2:], dynamics.forward_dynamics(params, y[:2], y[2:], tau)])

    d0, dd0 = start_state(CLASSIC)
    y0 = np.concatenate([np.asarray(d0) - e0, np.asarray(dd0) - edot0])
    t = np.linspace(0.0, 3.0, 301)
    sol = solve_ivp(rhs, (0, 3.0), y0, method="DOP853", t_eval=t, rtol=1e-12, atol=1e-12)
    e = CLASSIC.sample(t)[0] - sol.y[:2].T
    # ζ = √2/2, w0 = 4: e(t) = exp(-ζ w0 t) (e0 cos wd t + (ė0 + ζ w0 e0) / wd sin wd t)
    w0, z = 4.0, math.sqrt(2) / 2
    wd = w0 * math.sqrt(1 - z * z)
    tt = t[:, None]
    closed = np.exp(-z * w0 * tt) * (
        e0 * np.cos(wd * tt) + (edot0 + z * w0 * e0) / wd * np.sin(wd * tt)
    )
    np.testing.assert_allclose(e, closed, rtol=0, atol=1e-8)


def test_hold_error_is_order_dt_and_the_feedforward_is_worth_orders_of_magnitude(params):
    errors = {}
    for dt in (0.001, 0.0005):
        m = load_model(timestep=dt)
        q0, w0 = start_state(CLASSIC)
        traj = simulate(
            m, one_step_tracking(params, paper_joints(), CLASSIC), InitialState(q0, w0),
            duration=2.0, target=CLASSIC,
        )  # fmt: skip
        errors[dt] = np.abs(traj.q_target - traj.q).max()
    # measured: 4.20e-3 rad at 1 ms, 2.10e-3 at 0.5 ms, ratio 2.00
    assert errors[0.001] < 5e-3
    assert 1.9 < errors[0.001] / errors[0.0005] < 2.1
    q0, w0 = start_state(CLASSIC)
    lagging = simulate(
        load_model(),
        one_step_tracking(params, paper_joints(), CLASSIC, feedforward=False),
        InitialState(q0, w0),
        duration=2.0,
        target=CLASSIC,
    )
    lag = np.abs(lagging.q_target - lagging.q).max()
    # measured: 0.816 rad without θ̈d, 194x the 1 ms hold error
    assert lag > 100 * errors[0.001]


def test_preview_mpc_on_a_constant_reference_is_the_set_point_mpc(params, rng):
    lim = TorqueLimits((50.0, 50.0))
    preview = PreviewMPC(params, DEFAULT_MPC, StepReference(PAPER_QD), tau_max=lim)
    plain = ConstrainedMPC(params, DEFAULT_MPC, PAPER_QD, tau_max=lim)
    for state in [(*PAPER_Q0, 0.0, 0.0), *rng.uniform(-2, 2, (5, 4))]:
        a = preview.control(0.0, *state)
        b = plain.control(0.0, *state)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)


def test_preview_mpc_beats_the_clipped_one_step_law_on_the_fast_move_at_50_nm(model, params):
    # Slow by nature: the preview MPC solves its constrained QP (OSQP) at each of 2000 steps.
    lim = TorqueLimits((50.0, 50.0))
    plant = build_plant(limits=lim)
    q0, w0 = start_state(FAST)
    runs = {}
    for name, ctrl in {
        "one_step": one_step_tracking(params, paper_joints(), FAST, tau_max=lim),
        "mpc": PreviewMPC(params, DEFAULT_MPC, FAST, tau_max=lim),
    }.items():
        runs[name] = simulate(plant, ctrl, InitialState(q0, w0), duration=2.0, target=FAST)
        assert np.abs(runs[name].tau).max() <= 50.0 + 1e-9
    clipped, preview = _rms(runs["one_step"]), _rms(runs["mpc"])
    # measured: 0.547 rad clipped, 0.197 rad with preview (ratio 0.36)
    assert preview < 0.5 * clipped, (preview, clipped)


@pytest.mark.parametrize("name", ["lq", "ct_pd", "nmpc"])
def test_every_tracking_controller_tracks_and_keeps_the_box(model, params, name):
    # Slow for nmpc by nature: an NLP solve every 20 ms over 3 s of runs.
    lim = TorqueLimits((50.0, 50.0))
    ref = QuinticReference((0.3, 0.2), (1.2, -0.8), 1.5)
    build = {
        "lq": lambda limits: lq_tracking(params, ref, tau_max=limits),
        "ct_pd": lambda limits: ct_pd_tracking(params, ref, tau_max=limits),
        "nmpc": lambda limits: TrackingNMPC(params, ref, tau_max=limits),
    }[name]
    every = 20 if name == "nmpc" else 1
    q0, w0 = start_state(ref)
    free = simulate(model, build(None), InitialState(q0, w0), duration=2.0, target=ref,
                    control_every=every)  # fmt: skip
    # measured RMS: lq 4.5e-4, ct_pd 4.0e-4 rad (1 ms hold), nmpc 7e-3 rad (20 ms period)
    assert _rms(free) < (1e-2 if name == "nmpc" else 1e-3)
    boxed = simulate(build_plant(limits=lim), build(lim), InitialState(q0, w0),
                     duration=1.0, target=ref, control_every=every)  # fmt: skip
    assert np.abs(boxed.tau).max() <= 50.0 + 1e-9


def test_design_of_the_tracking_law_is_eq_15(params):
    d = design_from_spec(4.0)
    ctrl = one_step_tracking(params, (d, d), StepReference((0.4, -0.3)))
    assert ctrl.gains == ((d.k1, d.k2, d.k3),) * 2


def test_the_tracking_nmpc_on_fatrop_solves_ipopts_nlp(params):
    # The tracking NMPC shares the shooting builder: FATROP finds its stage structure too.
    ref = QuinticReference((0.3, 0.2), (1.2, -0.8), 1.5)
    spec = NMPCSpec(tol=1e-12, max_iter=200)
    fatrop, ipopt = (
        TrackingNMPC(params, ref, spec=dataclasses.replace(spec, solver=s), tau_max=50.0)
        for s in ("fatrop", "ipopt")
    )
    q0, w0 = start_state(ref)
    for t, dq in ((0.0, 0.0), (0.3, 0.05), (0.6, -0.05)):
        state = (q0[0] + dq, q0[1] - dq, w0[0], w0[1])
        np.testing.assert_allclose(fatrop.control(t, *state), ipopt.control(t, *state), atol=1e-6)
    assert fatrop.log.status == ["solved"] * 3 and ipopt.log.status == ["solved"] * 3

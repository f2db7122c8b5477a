"""The MuJoCo closed loop against references that do not use MuJoCo."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from twolink_mj.control.design import design_from_spec
from twolink_mj.control.paper_mpc import FeedbackLinearizedMPC
from twolink_mj.errors import ConfigError, SimulationDiverged
from twolink_mj.plant import dynamics
from twolink_mj.plant.mjcf import load_model
from twolink_mj.plant.params import ArmParams
from twolink_mj.runs.config import PAPER_Q0, PAPER_QD
from twolink_mj.sim.closed_loop import simulate as _simulate
from twolink_mj.sim.linear_reference import continuous_response, linear_loop_of
from twolink_mj.sim.trajectory import InitialState

ASYM_Q0 = (0.3, 0.2)
ASYM_QD = (1.2, -0.8)


_RUNS: dict[int, tuple] = {}


def simulate(model, ctrl, initial, **kwargs):
    """The closed loop with the target and linearizing torque of the paper's controller."""
    kwargs.setdefault("target", ctrl.q_target)
    kwargs.setdefault("linearizing_torque", ctrl.linearizing_torque)
    traj = _simulate(model, ctrl, initial, **kwargs)
    _RUNS[id(traj)] = (ctrl, initial, kwargs.get("control_every", 1))
    return traj


def linear(traj):
    """The ideal linear loop (exact sampled-data solution) on the rows of a run above."""
    ctrl, initial, every = _RUNS[id(traj)]
    return linear_loop_of(
        ctrl.joints,
        ctrl.q_target,
        initial.q,
        initial.qdot,
        dt=traj.timestep,
        n=traj.n,
        control_every=every,
    )


def _paper_controller(params, coriolis="lagrangian", w0=(4.0, 4.0), qd=PAPER_QD):
    joints = (design_from_spec(w0[0]), design_from_spec(w0[1]))
    return FeedbackLinearizedMPC(params, joints, qd, coriolis)


def test_synthetic_hold_matches_exact_sampled_data_solution(model, params):
    traj = simulate(
        model, _paper_controller(params), InitialState(PAPER_Q0), duration=3.0, hold="synthetic"
    )
    assert traj.n == 3001
    # q_linear is the exact discrete-time solution of the linearized digital loop.
    assert np.abs(traj.q - linear(traj)[0]).max() <= 1e-8
    assert np.abs(traj.qdot - linear(traj)[1]).max() <= 1e-7


def test_torque_hold_matches_a_tight_ode_solve_of_the_held_loop(model, params):
    # 3000 DOP853 solves at rtol 1e-12, one per held-torque interval of the paper's 3 s run;
    # the independent reference needs every interval. Its right-hand side is the analytic
    # M and C + G on floats (checked against MuJoCo's in tests/plant), with the 2 x 2 solve
    # by Cramer's rule: a fifth of the cost of the batched arrays' per call.
    ctrl = _paper_controller(params)
    traj = simulate(model, ctrl, InitialState(PAPER_Q0), duration=3.0)
    dt = model.opt.timestep
    terms = dynamics.float_terms(params)
    x = np.array([*PAPER_Q0, 0.0, 0.0])
    ref = [x[:2].copy()]
    for _ in range(traj.n - 1):
        tau1, tau2 = ctrl.control(0.0, *x)[:2]

        def rhs(_t, y, tau1=tau1, tau2=tau2):
            q1, q2, w1, w2 = y.tolist()
            m11, m12, m22, b1, b2 = terms(q1, q2, w1, w2)
            r1, r2 = tau1 - b1, tau2 - b2
            det = m11 * m22 - m12 * m12
            return np.array([w1, w2, (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det])

        x = solve_ivp(rhs, (0.0, dt), x, method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
        ref.append(x[:2].copy())
    assert np.abs(traj.q - np.array(ref)).max() <= 1e-8


@pytest.mark.parametrize("hold", ["torque", "synthetic"])
def test_digital_loop_is_within_the_hold_error_of_the_continuous_loop(params, hold):
    errors = {}
    for dt in (0.002, 0.001):
        m = load_model(timestep=dt)
        traj = simulate(
            m, _paper_controller(params), InitialState(PAPER_Q0), duration=3.0, hold=hold
        )
        joints = (design_from_spec(4.0),) * 2
        q_cont, _ = continuous_response(joints, PAPER_QD, PAPER_Q0, (0, 0), traj.t)
        errors[dt] = np.abs(traj.q - q_cont).max()
    # O(dt): a few mrad at 1 ms, halving with dt.
    assert errors[0.001] < 6e-3
    assert 1.8 < errors[0.002] / errors[0.001] < 2.2


def test_continuous_reference_is_the_second_order_step_response():
    joints = (design_from_spec(4.0),) * 2
    t = np.linspace(0, 3, 301)
    q, qdot = continuous_response(joints, (1.0, 1.0), (0.0, 0.0), (0.0, 0.0), t)
    w0, z = 4.0, math.sqrt(2) / 2
    wd = w0 * math.sqrt(1 - z * z)
    closed = 1 - np.exp(-z * w0 * t) * (np.cos(wd * t) + z / math.sqrt(1 - z * z) * np.sin(wd * t))
    np.testing.assert_allclose(q[:, 0], closed, atol=1e-12)
    rate = w0 / math.sqrt(1 - z * z) * np.exp(-z * w0 * t) * np.sin(wd * t)
    np.testing.assert_allclose(qdot[:, 0], rate, atol=1e-12)


def test_asymmetric_maneuver_separates_the_coriolis_variants(model, params):
    start = InitialState(ASYM_Q0)
    derived = simulate(
        model, _paper_controller(params, qd=ASYM_QD), start, duration=3.0, hold="synthetic"
    )
    printed = simulate(
        model,
        _paper_controller(params, "printed", qd=ASYM_QD),
        start,
        duration=3.0,
        hold="synthetic",
    )
    assert np.abs(derived.q - linear(derived)[0]).max() <= 1e-8
    assert np.abs(printed.q - linear(printed)[0]).max() > 1e-3


def test_paper_maneuver_hides_the_coriolis_error(model, params):
    start = InitialState(PAPER_Q0)
    derived = simulate(model, _paper_controller(params), start, duration=3.0, hold="synthetic")
    printed = simulate(
        model, _paper_controller(params, "printed"), start, duration=3.0, hold="synthetic"
    )
    np.testing.assert_allclose(derived.qdot[:, 1], -derived.qdot[:, 0], atol=1e-9)
    assert np.abs(printed.q - derived.q).max() <= 1e-8


def test_per_joint_designs_stay_linear(model, params):
    ctrl = _paper_controller(params, w0=(4.0, 9.0), qd=ASYM_QD)
    traj = simulate(model, ctrl, InitialState(ASYM_Q0), duration=3.0, hold="synthetic")
    assert np.abs(traj.q - linear(traj)[0]).max() <= 1e-8


def test_control_period_of_several_steps_matches_its_linear_loop(model, params):
    traj = simulate(
        model,
        _paper_controller(params),
        InitialState(PAPER_Q0),
        duration=3.0,
        hold="synthetic",
        control_every=10,
    )
    assert np.abs(traj.q - linear(traj)[0]).max() <= 1e-8
    # Held between control instants.
    assert np.all(traj.v[1:10] == traj.v[0]) and np.any(traj.v[10] != traj.v[0])


def test_recorded_torques_are_what_mujoco_applied(model, params):
    traj = simulate(model, _paper_controller(params), InitialState(PAPER_Q0), duration=1.0)
    np.testing.assert_array_equal(traj.tau_applied, traj.tau)
    data = mujoco.MjData(model)
    data.qpos[:] = traj.q[500]
    data.qvel[:] = traj.qdot[500]
    data.ctrl[:] = traj.tau[500]
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(
        data.qacc,
        dynamics.forward_dynamics(params, traj.q[500], traj.qdot[500], traj.tau[500]),
        atol=1e-8,
    )


def test_tip_and_elbow_follow_forward_kinematics(model, params):
    traj = simulate(model, _paper_controller(params), InitialState(PAPER_Q0), duration=0.5)
    elbow, tip = dynamics.forward_kinematics(params, traj.q)
    np.testing.assert_allclose(traj.elbow, elbow, rtol=0, atol=1e-12)
    np.testing.assert_allclose(traj.tip, tip, rtol=0, atol=1e-12)
    np.testing.assert_allclose(traj.tip[0], (0.0 + 1.0, 0.0 + 1.0), atol=1e-12)


def test_huge_state_stops_the_run_and_keeps_what_was_recorded(model, params):
    with pytest.raises(SimulationDiverged, match="kept the") as info:
        simulate(
            model, _paper_controller(params), InitialState((0.1, 0.2), (1e11, 0.0)), duration=1.0
        )
    assert info.value.trajectory.n < 1001
    assert not info.value.trajectory.complete


class _NanAfter:
    """A controller that returns NaN torque from step 100 on."""

    def __init__(self, inner):
        self.inner, self.params, self.q_target, self.k = inner, inner.params, inner.q_target, 0

    def reset(self, t0, q, qdot):
        self.inner.reset(t0, q, qdot)

    def control(self, t, *x):
        self.k += 1
        out = self.inner.control(t, *x)
        return (math.nan, math.nan, *out[2:]) if self.k > 100 else out

    def linearizing_torque(self, *a):
        return self.inner.linearizing_torque(*a)


def test_nan_control_stops_the_run(model, params):
    with pytest.raises(SimulationDiverged) as info:
        simulate(model, _NanAfter(_paper_controller(params)), InitialState(PAPER_Q0), duration=1.0)
    assert info.value.trajectory.n == 100


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"duration": 0.0}, "duration = 0 must be > 0"),
        ({"duration": -1.0}, "duration = -1 must be > 0"),
        ({"duration": float("inf")}, "duration = inf is not finite"),
        ({"control_every": 0}, "control_every = 0"),
        ({"hold": "both"}, "hold = 'both'"),
        ({"q_noise_std": -1.0}, "q_noise_std = -1 must be >= 0"),
    ],
)
def test_bad_run_parameters(model, params, kwargs, match):
    args = {"duration": 1.0, **kwargs}
    with pytest.raises(ConfigError, match=match):
        simulate(model, _paper_controller(params), InitialState(PAPER_Q0), **args)


def test_measurement_noise_is_seeded(model, params):
    runs = [
        simulate(
            model,
            _paper_controller(params),
            InitialState(PAPER_Q0),
            duration=0.2,
            q_noise_std=1e-3,
            seed=s,
        )
        for s in (1, 1, 2)
    ]
    np.testing.assert_array_equal(runs[0].q, runs[1].q)
    assert np.abs(runs[0].q - runs[2].q).max() > 0


def test_zero_timestep_is_refused():
    with pytest.raises(ConfigError, match="timestep = 0 must be > 0"):
        load_model(timestep=0.0)
    m = load_model()
    m.opt.timestep = -0.001  # MuJoCo itself accepts this
    p = ArmParams.from_model(m)
    with pytest.raises(ConfigError, match="timestep = -0.001 must be > 0"):
        simulate(m, _paper_controller(p), InitialState(PAPER_Q0), duration=1.0)


def test_a_model_without_the_readout_sensors_gets_the_same_run(model, params):
    from twolink_mj.plant.mjcf import DEFAULT_MODEL_PATH, readout_sensors

    bare = mujoco.MjModel.from_xml_path(str(DEFAULT_MODEL_PATH))
    assert readout_sensors(bare) is None and readout_sensors(model) == 0
    ctrl = _paper_controller(params)
    sensed = simulate(model, ctrl, InitialState(PAPER_Q0), duration=0.3)
    computed = simulate(bare, ctrl, InitialState(PAPER_Q0), duration=0.3)
    for name in ("q", "qdot", "tau", "tau_applied", "elbow"):
        np.testing.assert_array_equal(getattr(computed, name), getattr(sensed, name), name)
    np.testing.assert_array_equal(computed.tip, sensed.tip)


def test_watch_sees_each_state_as_recorded_and_changes_nothing(model, params):
    seen: list[tuple[float, list[float], list[float]]] = []

    def watch(t, data):
        seen.append((t, data.qpos.tolist(), data.qvel.tolist()))

    plain = simulate(model, _paper_controller(params), InitialState(PAPER_Q0), duration=0.5)
    watched = simulate(
        model,
        _paper_controller(params),
        InitialState(PAPER_Q0),
        duration=0.5,
        watch=watch,
        watch_every=40,
    )
    for name in ("t", "q", "qdot", "tau", "tau_applied"):
        assert np.array_equal(getattr(plain, name), getattr(watched, name)), name
    rows = [round(t / plain.timestep) for t, _, _ in seen]
    assert rows == [*range(40, 500, 40), 500]  # every 40 steps, and the end
    for (_, q, qdot), row in zip(seen, rows, strict=True):
        assert q == plain.q[row].tolist() and qdot == plain.qdot[row].tolist()
    with pytest.raises(ConfigError, match="watch_every = 0"):
        simulate(model, _paper_controller(params), InitialState(PAPER_Q0), duration=0.1,
                 watch=watch, watch_every=0)  # fmt: skip


def test_chunks_joined_are_the_trajectory_bit_for_bit(model, params):
    parts: list = []
    seen: list[float] = []
    plain = simulate(model, _paper_controller(params), InitialState(PAPER_Q0), duration=1.0)
    chunked = simulate(
        model,
        _paper_controller(params),
        InitialState(PAPER_Q0),
        duration=1.0,
        chunk=parts.append,
        chunk_time=0.25,
        watch=lambda t, _data: seen.append(t),
        watch_every=100,
    )
    # A chunk every 250 steps, then the final row; watch keeps its own period.
    assert [p.n for p in parts] == [250, 250, 250, 250, 1]
    assert [round(t / plain.timestep) for t in seen] == [*range(100, 1000, 100), 1000]
    assert [p.complete for p in parts] == [False] * 4 + [True]
    for name in ("t", "q", "qdot", "tau", "tau_applied", "q_target", "elbow", "tip", "v"):
        assert np.array_equal(getattr(plain, name), getattr(chunked, name)), name
        joined = np.concatenate([getattr(p, name) for p in parts])
        assert np.array_equal(joined, getattr(plain, name)), name
    with pytest.raises(ConfigError, match="chunk_time"):
        simulate(model, _paper_controller(params), InitialState(PAPER_Q0), duration=0.1,
                 chunk=parts.append, chunk_time=0.0)  # fmt: skip

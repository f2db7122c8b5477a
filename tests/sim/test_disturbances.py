"""Noise, quantization, delay, an external torque and the divergence limit, on tiny runs.

Each is checked against the formula of :mod:`twolink_mj.sim.disturbance`, computed here
independently (numpy's draws, ``Δ · round(x / Δ)``, a hand-written ``mj_step`` loop), to the bit.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from twolink_mj.errors import ConfigError, SimulationDiverged
from twolink_mj.plant.mjcf import load_model
from twolink_mj.runs.config import RunConfig, execute
from twolink_mj.sim.closed_loop import simulate
from twolink_mj.sim.disturbance import DIVERGENCE_RATE, Disturbances, TorqueDisturbance
from twolink_mj.sim.trajectory import InitialState

Q0 = (0.3, 0.2)


class Recorder:
    """A PD that records what it sees and what it returns, call by call."""

    def __init__(self, kp: float = 30.0, kd: float = 8.0) -> None:
        self.kp, self.kd = kp, kd
        self.seen: list[tuple[float, ...]] = []
        self.outs: list[tuple[float, float]] = []

    def reset(self, t0, q, qdot) -> None:
        self.seen, self.outs = [], []

    def control(self, t, q1, q2, w1, w2):
        out = (-self.kp * q1 - self.kd * w1, -self.kp * q2 - self.kd * w2)
        self.seen.append((t, q1, q2, w1, w2))
        self.outs.append(out)
        return out


def run(model, ctrl, dist=None, *, every=1, duration=0.05, seed=3, **kw):
    return simulate(
        model,
        ctrl,
        InitialState(Q0, (0.5, -0.4)),
        duration=duration,
        target=(0.0, 0.0),
        control_every=every,
        disturbances=dist,
        seed=seed,
        **kw,
    )


@pytest.mark.parametrize("every", [1, 5])
def test_controller_sees_quantized_noisy_angles_and_noisy_rates(model, every):
    dist = Disturbances(q_noise=2e-3, qdot_noise=0.05, quantization=1e-3)
    ctrl = Recorder()
    traj = run(model, ctrl, dist, every=every)
    n_steps = traj.n - 1
    rng = np.random.default_rng(3)
    nq = rng.normal(0.0, 2e-3, (n_steps + 1, 2))
    nw = rng.normal(0.0, 0.05, (n_steps + 1, 2))
    rows = np.arange(0, traj.n, every)  # physics step s of each control instant
    seen = np.array(ctrl.seen)
    np.testing.assert_array_equal(seen[:, 0], traj.t[rows])
    np.testing.assert_array_equal(seen[:, 1:3], 1e-3 * np.round((traj.q[rows] + nq[rows]) / 1e-3))
    np.testing.assert_array_equal(seen[:, 3:5], traj.qdot[rows] + nw[rows])
    assert np.all(np.abs(seen[:, 1:3] / 1e-3 - np.round(seen[:, 1:3] / 1e-3)) < 1e-9)


def test_rate_noise_alone_is_the_first_draw_and_leaves_angles_exact(model):
    ctrl = Recorder()
    traj = run(model, ctrl, Disturbances(qdot_noise=0.05))
    nw = np.random.default_rng(3).normal(0.0, 0.05, (traj.n, 2))
    seen = np.array(ctrl.seen)
    np.testing.assert_array_equal(seen[:, 1:3], traj.q)
    np.testing.assert_array_equal(seen[:, 3:5], traj.qdot + nw)


def test_quantization_alone_rounds_half_to_even(model):
    ctrl = Recorder()
    traj = run(model, ctrl, Disturbances(quantization=0.25))
    seen = np.array(ctrl.seen)
    np.testing.assert_array_equal(seen[:, 1:3], 0.25 * np.round(traj.q / 0.25))
    assert set(np.unique(seen[:, 1:3])) <= {0.0, 0.25, 0.5}
    np.testing.assert_array_equal(seen[:, 3:5], traj.qdot)  # rates are not quantized


def test_q_noise_std_is_disturbances_q_noise_and_not_both(model):
    a = run(model, Recorder(), q_noise_std=1e-3)
    b = run(model, Recorder(), Disturbances(q_noise=1e-3))
    np.testing.assert_array_equal(a.q, b.q)
    with pytest.raises(ConfigError, match="q_noise_std = 0.001 and disturbances"):
        run(model, Recorder(), Disturbances(delay=1), q_noise_std=1e-3)
    with pytest.raises(ConfigError, match="give the angle noise once"):
        RunConfig(q_noise_std=1e-3, disturbances=Disturbances(q_noise=1e-3))


@pytest.mark.parametrize(("delay", "every"), [(1, 1), (3, 1), (2, 5)])
def test_applied_output_is_the_one_computed_delay_periods_earlier(model, delay, every):
    ctrl = Recorder()
    traj = run(model, ctrl, Disturbances(delay=delay), every=every)
    outs = np.array(ctrl.outs)  # one per control instant, as computed
    k = np.arange(traj.n) // every  # the instant each row is held from
    np.testing.assert_array_equal(traj.tau, outs[np.maximum(k - delay, 0)])
    # and what the controller computed is its law on the state it saw at its own instant
    seen = np.array(ctrl.seen)
    np.testing.assert_array_equal(seen[:, 1:3], traj.q[::every])


def test_delayed_v_is_held_under_synthetic_hold(model, params):
    from twolink_mj.runs.config import paper_joints

    config = RunConfig(
        duration=0.2, control_every=10, hold="synthetic", disturbances=Disturbances(delay=2)
    )
    traj = execute(config).trajectory
    d = paper_joints()[0]
    k = np.arange(traj.n) // 10
    row = 10 * np.maximum(k - 2, 0)  # the row whose state the applied v was computed on
    expected = d.k3 * np.asarray(config.q_target) - d.k1 * traj.q[row] - d.k2 * traj.qdot[row]
    np.testing.assert_allclose(traj.v, expected, rtol=0, atol=1e-12)
    assert traj.v is not None and not np.array_equal(traj.v[30], traj.v[0])


def manual_push(model, tau, q0, n_steps, on) -> np.ndarray:
    """mj_step with zero control and qfrc_applied = tau on the steps where ``on(t)``."""
    data = mujoco.MjData(model)
    data.qpos[:] = q0
    qs = [data.qpos.copy()]
    for t in (np.arange(n_steps) * model.opt.timestep).tolist():
        data.qfrc_applied[:] = tau if on(t) else (0.0, 0.0)
        mujoco.mj_step(model, data)
        qs.append(data.qpos.copy())
    return np.array(qs)


class Zero:
    def reset(self, t0, q, qdot) -> None:
        pass

    def control(self, t, q1, q2, w1, w2):
        return 0.0, 0.0


@pytest.mark.parametrize("text", ["pulse:3,-2@0.0105+0.02", "step:0,4@0.03"])
def test_external_torque_acts_on_the_steps_of_its_window(text):
    push = TorqueDisturbance.parse(text)
    model = load_model(gravity=0.0)
    traj = simulate(
        model,
        Zero(),
        InitialState(Q0),
        duration=0.06,
        target=Q0,
        disturbances=Disturbances(torque=push),
    )
    start, end = push.start, push.start + push.duration
    expected = manual_push(model, push.tau, Q0, traj.n - 1, lambda t: start <= t < end)
    np.testing.assert_array_equal(traj.q, expected)
    # Without gravity and control the arm sits still until the first step of the window.
    first = math.ceil(start / model.opt.timestep - 1e-9)
    assert np.all(traj.q[: first + 1] == Q0) and np.any(traj.q[first + 1] != Q0)


def test_a_rate_past_the_divergence_limit_stops_the_run(model):
    # 1e5 N m on the shoulder: |q̇| passes 1e4 rad/s within a second; MuJoCo would not warn.
    class Push:
        def reset(self, t0, q, qdot) -> None:
            pass

        def control(self, t, q1, q2, w1, w2):
            return 1e5, 0.0

    with pytest.raises(SimulationDiverged, match="DIVERGENCE_RATE") as info:
        simulate(model, Push(), InitialState(Q0), duration=5.0, target=Q0)
    traj = info.value.trajectory
    # The same steps by hand: the first state past the limit is row traj.n.
    data = mujoco.MjData(model)
    data.qpos[:] = Q0
    data.ctrl[:] = (1e5, 0.0)
    rates = [data.qvel.copy()]
    while np.all(np.abs(rates[-1]) <= DIVERGENCE_RATE):
        mujoco.mj_step(model, data)
        rates.append(data.qvel.copy())
    assert traj.n == len(rates) - 1 > 10
    np.testing.assert_array_equal(traj.qdot, np.array(rates[:-1]))
    assert not traj.complete


def test_a_nan_rate_counts_as_diverged(model):
    initial = InitialState(Q0)
    object.__setattr__(initial, "qdot", (float("nan"), 0.0))  # InitialState refuses NaN itself
    with pytest.raises(SimulationDiverged, match=r"\(nan, 0\) rad/s") as info:
        simulate(model, Zero(), initial, duration=0.01, target=Q0)
    assert info.value.trajectory.n == 0


def test_disturbances_reach_the_run_config():
    push = TorqueDisturbance((5, 0), 0.1)
    dist = Disturbances(qdot_noise=0.01, quantization=1e-3, delay=2, torque=push)
    config = RunConfig(duration=0.3, seed=5, disturbances=dist)
    a = execute(config).trajectory
    np.testing.assert_array_equal(a.q, execute(config).trajectory.q)  # seeded
    assert not np.array_equal(a.q, execute(RunConfig(duration=0.3, seed=5)).trajectory.q)
    assert config.as_dict()["disturbances"] == {
        "q_noise_rad": 0.0,
        "qdot_noise_rad_s": 0.01,
        "quantization_rad": 1e-3,
        "delay_periods": 2,
        "torque": "step:5,0@0.1",
    }

"""Offset-free laws: the offset removed to 1e-6 rad with d̂ equal to the closed-form lumped
disturbance, nothing changed on a perfect model, no windup in the torque box, hunting against
Coulomb friction detected, and settling from noisy, quantized angles alone."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import fsolve

from twolink_mj.control.baselines import LinearLawController, one_step_clipped
from twolink_mj.control.mpc_qp import ConstrainedMPC
from twolink_mj.control.offset_free import (
    LQIController,
    OffsetFreeMPC,
    lqi_gains,
    one_step_offset_free,
)
from twolink_mj.errors import ConfigError
from twolink_mj.experiments.catalog.controllers import CONTROLLERS, DEFAULT_MPC
from twolink_mj.plant import dynamics
from twolink_mj.plant.builder import build_plant, nominal_params
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.perturbation import PlantPerturbation
from twolink_mj.plant.torque_box import TorqueLimits
from twolink_mj.runs.config import PAPER_Q0, PAPER_QD, paper_joints
from twolink_mj.sim.closed_loop import simulate
from twolink_mj.sim.disturbance import Disturbances
from twolink_mj.sim.metrics import run_metrics
from twolink_mj.sim.trajectory import InitialState

NOMINAL = nominal_params()
QD = np.array(PAPER_QD)


def _build(name, limits=None, **kw):
    joints = paper_joints()
    return {
        "one_step_of": lambda: one_step_offset_free(
            NOMINAL, joints, PAPER_QD, tau_max=limits, **kw
        ),
        "mpc_of": lambda: OffsetFreeMPC(NOMINAL, DEFAULT_MPC, PAPER_QD, tau_max=limits, **kw),
        "lqi": lambda: LQIController(NOMINAL, PAPER_QD, tau_max=limits, **kw),
    }[name]()


def _plain_offset(plant: ArmParams, k1: float) -> np.ndarray:
    """θd - θ at the plain law's equilibrium: G(θ) = M̂(θ) k1 (θd - θ) + Ĝ(θ) (closed form)."""

    def residual(q):
        v = k1 * (QD - q)
        return (
            dynamics.gravity(plant, q)
            - dynamics.mass_matrix(NOMINAL, q) @ v
            - dynamics.gravity(NOMINAL, q)
        )

    return QD - fsolve(residual, QD, xtol=1e-13)


def _lumped_d(plant: ArmParams) -> np.ndarray:
    """d = M̂(θd)⁻¹ (Ĝ(θd) - G(θd)) [rad/s^2]: the sign of θ̈ = v + d at rest."""
    m = dynamics.mass_matrix(NOMINAL, QD)
    return np.linalg.solve(m, dynamics.gravity(NOMINAL, QD) - dynamics.gravity(plant, QD))


@pytest.mark.parametrize("perturbation", ["mass2=1.5", "payload=0.5", "gravity=12"])
@pytest.mark.parametrize("name", ["one_step_of", "mpc_of", "lqi"])
def test_offset_removed_and_estimate_is_the_closed_form_disturbance(perturbation, name):
    model = build_plant(perturbation=PlantPerturbation.parse(perturbation))
    plant = ArmParams.from_model(model)
    plain = _plain_offset(plant, paper_joints()[0].k1)
    assert np.max(np.abs(plain)) >= 0.1  # the plain law stops this far away (closed form)
    ctrl = _build(name)
    traj = simulate(model, ctrl, InitialState(PAPER_Q0), duration=12.0, target=PAPER_QD)
    np.testing.assert_allclose(traj.q[-1], QD, rtol=0, atol=1e-6)
    np.testing.assert_allclose(ctrl.disturbance_estimate, _lumped_d(plant), rtol=0, atol=1e-6)


def test_plain_closed_form_offset_is_what_the_plain_law_does():
    model = build_plant(perturbation=PlantPerturbation.parse("mass2=1.5"))
    traj = simulate(
        model,
        one_step_clipped(NOMINAL, paper_joints(), PAPER_QD),
        InitialState(PAPER_Q0),
        duration=12.0,
        target=PAPER_QD,
    )
    expect = _plain_offset(ArmParams.from_model(model), paper_joints()[0].k1)
    np.testing.assert_allclose(QD - traj.q[-1], expect, atol=1e-7)
    assert expect == pytest.approx((0.1532178, -0.1255517), abs=1e-6)


def test_perfect_model_offset_free_one_step_is_the_plain_law():
    # With v held (hold="synthetic") and a perfect model, θ̈ = v exactly over each step, so the
    # observer has nothing to find: d̂ stays at round-off and the runs agree to round-off.
    model = build_plant()
    runs = []
    for ctrl in (
        one_step_clipped(NOMINAL, paper_joints(), PAPER_QD),
        one_step_offset_free(NOMINAL, paper_joints(), PAPER_QD),
    ):
        runs.append(
            simulate(
                model,
                ctrl,
                InitialState(PAPER_Q0),
                duration=3.0,
                target=PAPER_QD,
                hold="synthetic",
                linearizing_torque=ctrl.linearizing_torque,
            )
        )
    assert np.max(np.abs(ctrl.disturbance_estimate)) < 1e-8
    np.testing.assert_allclose(runs[1].q, runs[0].q, rtol=0, atol=1e-10)
    np.testing.assert_allclose(runs[1].tau, runs[0].tau, rtol=0, atol=1e-7)


def test_perfect_model_torque_held_laws_agree_once_the_estimate_has_converged():
    model = build_plant()
    plain = one_step_clipped(NOMINAL, paper_joints(), PAPER_QD)
    ours = one_step_offset_free(NOMINAL, paper_joints(), PAPER_QD)
    traj = simulate(model, ours, InitialState(PAPER_Q0), duration=8.0, target=PAPER_QD)
    assert np.max(np.abs(ours.disturbance_estimate)) < 1e-9
    state = (*traj.q[-1], *traj.qdot[-1])
    np.testing.assert_allclose(
        ours.control(8.001, *state), plain.control(8.001, *state), rtol=1e-12, atol=1e-9
    )


class _Tracked:
    """Records the largest |d̂| (or |k_i σ|) over a run."""

    def __init__(self, ctrl):
        self.ctrl, self.peak = ctrl, 0.0
        self.linearizing_torque = ctrl.linearizing_torque

    def reset(self, t0, q, qdot):
        self.ctrl.reset(t0, q, qdot)

    def control(self, t, q1, q2, w1, w2):
        out = self.ctrl.control(t, q1, q2, w1, w2)
        self.peak = max(self.peak, *map(abs, self.ctrl.disturbance_estimate))
        return out


def _plain(name, lim):
    """The law without its cure; for LQI its own PD part (the same k1, k2, no integral)."""
    if name == "one_step_of":
        return one_step_clipped(NOMINAL, paper_joints(), PAPER_QD, tau_max=lim)
    if name == "mpc_of":
        return ConstrainedMPC(NOMINAL, DEFAULT_MPC, PAPER_QD, tau_max=lim)
    return LinearLawController(NOMINAL, (_lqi_pd(),) * 2, PAPER_QD, tau_max=lim)


# Overshoot margins [percentage points of the step] over the plain law's.
@pytest.mark.parametrize("name, margin_pct", [("one_step_of", 0.5), ("mpc_of", 0.5), ("lqi", 1.0)])
def test_no_windup_in_the_torque_box(name, margin_pct):
    lim = TorqueLimits.of(50.0)
    model = build_plant(limits=lim)
    ours = _Tracked(_build(name, lim))
    over = []
    for ctrl in (_plain(name, lim), ours):
        traj = simulate(model, ctrl, InitialState(PAPER_Q0), duration=4.0, target=PAPER_QD)
        m = run_metrics(traj, limits=lim)
        assert m.joints[0].time_at_limit > 0.1  # the box is really active
        over.append([j.overshoot_pct for j in m.joints])
    assert np.all(np.array(over[1]) <= np.array(over[0]) + margin_pct)
    # The estimate stays bounded on a perfect model: the box cannot wind it up.
    assert ours.peak < 5.0


def _lqi_pd():
    _, k1, k2 = lqi_gains(16.0, 1.0, 1 / 16, 1 / 256)
    return (k1, k2, k1)


@pytest.mark.parametrize(("name", "duration"), [("one_step_of", 60.0), ("lqi", 100.0)])
def test_coulomb_friction_hunting_is_detected_not_called_settled(name, duration):
    # Integral action against Coulomb friction (MuJoCo's frictionloss, 2 N m a joint) on a
    # mis-modelled arm: the estimate charges until the joint breaks away, overshoots and sticks
    # again, a slow stick-slip cycle about θd. The ±5 % band calls it settled; hunting() does not.
    model = build_plant(perturbation=PlantPerturbation.parse("friction1=2,friction2=2,mass2=1.5"))
    # The cycle is slow (20-40 s a swing pair), so each run is long enough for its last half
    # to hold two swings, which is what the metric needs to call it sustained.
    traj = simulate(model, _build(name), InitialState(PAPER_Q0), duration=duration, target=PAPER_QD)
    joints = run_metrics(traj).joints
    # Inside the ±5 % band at the end, but the metrics see the cycle and do not call it settled.
    assert all(np.isfinite(j.settling_time) for j in joints)
    assert any(j.hunting for j in joints), joints
    assert not all(j.settled for j in joints)


def test_plain_law_creeps_under_soft_friction_sticks_under_hard_and_does_not_hunt():
    # MuJoCo's frictionloss is soft: the plain law's arm is still creeping at 20 s, at
    # (0.089, -0.017) rad from θd and 1.3 / 3.9 mrad/s; with friction_impedance = 0.9999 it
    # holds at (0.068, 0.082) rad, under 1e-5 rad/s.
    plain = one_step_clipped(NOMINAL, paper_joints(), PAPER_QD)
    for edits, error, most, least in (
        ("friction1=2,friction2=2,mass2=1.5", (0.0892, -0.0170), 5e-3, 1e-3),
        ("friction1=2,friction2=2,mass2=1.5,friction_impedance=0.9999", (0.0675, 0.0820), 1e-5, 0),
    ):
        model = build_plant(perturbation=PlantPerturbation.parse(edits))
        traj = simulate(model, plain, InitialState(PAPER_Q0), duration=20.0, target=PAPER_QD)
        joints = run_metrics(traj).joints
        assert not any(j.hunting for j in joints)
        np.testing.assert_allclose([j.final_error for j in joints], error, atol=2e-4)
        drift = max(abs(j.drift_rate) for j in joints)
        assert least <= drift <= most, drift


class _AnglesOnly:
    """Hands the controller NaN rates: if it read them, its torque would be NaN."""

    def __init__(self, ctrl):
        self.ctrl = ctrl

    def reset(self, t0, q, qdot):
        self.ctrl.reset(t0, q, (0.0, 0.0))

    def control(self, t, q1, q2, w1, w2):
        return self.ctrl.control(t, q1, q2, math.nan, math.nan)


@pytest.mark.parametrize("name", ["one_step_of", "mpc_of", "lqi"])
def test_angles_only_with_noise_and_quantization_still_settles(name):
    model = build_plant(perturbation=PlantPerturbation.parse("mass2=1.5"))
    dist = Disturbances(q_noise=1e-4, quantization=1e-3)
    traj = simulate(
        model,
        _AnglesOnly(_build(name, feedback="observer")),
        InitialState(PAPER_Q0),
        duration=5.0,
        target=PAPER_QD,
        disturbances=dist,
        seed=3,
    )
    m = run_metrics(traj)
    assert all(j.settled for j in m.joints)
    assert all(j.settling_time < 2.0 for j in m.joints)
    # The offset falls to the encoder's resolution (1e-3 rad), from 0.15 rad for the plain law.
    assert max(abs(j.offset) for j in m.joints) < 1e-3


def test_registered_for_compare_and_sweep():
    for name in ("one_step_of", "one_step_of_ao", "mpc_of", "lqi"):
        assert name in CONTROLLERS


def test_bad_parameters_are_refused():
    with pytest.raises(ConfigError, match="feedback"):
        _build("one_step_of", feedback="estimated")
    with pytest.raises(ConfigError, match="integration_band"):
        LQIController(NOMINAL, PAPER_QD, integration_band=-1.0)
    with pytest.raises(ConfigError, match="q_i"):
        lqi_gains(0.0, 1.0, 1.0, 1.0)

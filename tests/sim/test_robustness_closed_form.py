"""The paper's controller on a plant it does not know, against what the math predicts.

* A mass, payload, gravity or external-torque error leaves a steady offset: at rest the
  commanded τ = M̂(θ) v + Ĝ(θ) with v = k1 (θd − θ) (the law v = k3 θd − k1 θ − k2 θ̇ at rest,
  k3 = k1) plus the push must hold the plant's G(θ), so K e = M̂(θ)⁻¹ (G(θ) − Ĝ(θ) − τ_ext) at
  θ = θd − e, solved here with ``scipy.optimize.root``, apart from any simulation.
* Coulomb friction f (no gravity) stops the arm where the commanded torque at rest no longer
  exceeds it: |(M̂(θ) K e)_i| <= f_i.
* A delay of d control periods: the sampled double integrator θ̈ = v with v held and
  v_k = k3 θd − k1 θ_{k−d} − k2 θ̇_{k−d} is stable up to the d* its characteristic roots
  give; the arm under ``hold="synthetic"`` (an exact double integrator) follows that
  recursion, decaying at d* − 1 and growing at d* + 1 as fast as the largest root says.
* Under ``hold="torque"`` (the default) the delayed torque carries a delayed gravity
  compensation too. Its loop is built here from MuJoCo and the controller alone, by finite
  differences: MuJoCo's map of one control period about θd (state and held torque), and the
  controller's torque as a function of the measured state. Its roots give d* (15 / 8 periods at
  10 ms, 158 / 88 at 1 ms, for w0 = 4 / 8), which :mod:`twolink_mj.sim.delay_limit` must match,
  and the arm started near θd decays at d* − 1 and grows at d* + 1 at the largest root's rate.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import mujoco
import numpy as np
import pytest
from scipy.optimize import root

from twolink_mj.control.design import JointDesign
from twolink_mj.control.paper_mpc import FeedbackLinearizedMPC
from twolink_mj.errors import SimulationDiverged
from twolink_mj.plant.builder import build_plant, nominal_params
from twolink_mj.plant.dynamics import gravity, mass_matrix
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.perturbation import PlantPerturbation
from twolink_mj.runs.config import (
    PAPER_Q0,
    PAPER_QD,
    RunConfig,
    RunResult,
    execute,
    paper_joints,
)
from twolink_mj.sim import delay_limit
from twolink_mj.sim.disturbance import Disturbances, TorqueDisturbance
from twolink_mj.sim.trajectory import Trajectory


def rest_offset(
    plant: ArmParams, nominal: ArmParams, k1: float, qd, tau_ext=(0.0, 0.0)
) -> np.ndarray:
    """e = θd − θ at which the law at rest holds the plant still, by a root finder."""
    qd = np.asarray(qd, dtype=float)

    def residual(e: np.ndarray) -> np.ndarray:
        q = qd - e
        rhs = gravity(plant, q) - gravity(nominal, q) - np.asarray(tau_ext)
        return k1 * e - np.linalg.solve(mass_matrix(nominal, q), rhs)

    sol = root(residual, np.zeros(2), method="hybr", tol=1e-14)
    assert sol.success, sol.message
    assert np.max(np.abs(residual(sol.x))) < 1e-12
    return np.asarray(sol.x)


NOMINAL = ArmParams(1.0, 1.0, 1.0, 1.0, 9.81)


@pytest.mark.parametrize(
    ("plant", "push", "params", "offset"),
    [
        ("mass2=1.5", None, ArmParams(1.0, 1.5, 1.0, 1.0, 9.81), (0.1532, -0.1256)),
        ("payload=0.5", None, ArmParams(1.0, 1.5, 1.0, 1.0, 9.81), (0.1532, -0.1256)),
        ("gravity=11", None, ArmParams(1.0, 1.0, 1.0, 1.0, 11.0), (0.0744, -0.0688)),
        ("", "step:3,-2@0", NOMINAL, (-0.1946, 0.3944)),
    ],
)
def test_final_error_is_the_closed_form_offset(plant, push, params, offset):
    config = RunConfig(
        duration=20.0,
        plant=PlantPerturbation.parse(plant),
        disturbances=Disturbances(torque=None if push is None else TorqueDisturbance.parse(push)),
    )
    result = execute(config)
    assert ArmParams.from_model(result.model) == params
    assert config.controller().params == NOMINAL
    design = config.joints[0]
    assert design.k3 == design.k1 and config.joints[1] == design
    tau_ext = (0.0, 0.0) if push is None else TorqueDisturbance.parse(push).tau
    e = rest_offset(params, NOMINAL, design.k1, PAPER_QD, tau_ext)
    traj = result.trajectory
    np.testing.assert_allclose(np.asarray(PAPER_QD) - traj.q[-1], e, rtol=0, atol=1e-6)
    np.testing.assert_allclose(e, offset, atol=1e-4)  # the sizes the README quotes
    assert np.max(np.abs(traj.qdot[-1])) < 1e-6


FRICTION_CASE: dict[str, Any] = dict(gravity=0.0, q0=(0.3, 0.2), q_target=(1.2, -0.8))
FRICTION = np.array([2.0, 1.0])  # [N m]


def _friction_run(duration: float, **extra: float) -> tuple[RunConfig, RunResult]:
    edits = {"friction1": FRICTION[0], "friction2": FRICTION[1], **extra}
    config = RunConfig(duration=duration, plant=PlantPerturbation.of(edits), **FRICTION_CASE)
    return config, execute(config)


def _motor_use(config: RunConfig, traj: Trajectory) -> np.ndarray:
    """|M̂ K e| / f per row: the law's torque at rest against the friction, (n, 2)."""
    e = np.asarray(config.q_target) - traj.q
    k1 = config.joints[0].k1
    commanded = np.einsum("nij,nj->ni", mass_matrix(config.nominal(), traj.q), k1 * e)
    return np.abs(commanded) / FRICTION  # > 1: the motor beats the friction


def test_coulomb_friction_creeps_inside_its_dead_band_as_mujoco_models_it():
    # No gravity on the plant nor in the controller's model: the law at rest commands M̂ K e.
    # MuJoCo's frictionloss is a soft constraint: inside the band the arm does not stop dead
    # but creeps. After 5 s it is at 0.895 / 0.935 of the band, creeping at 1.9 / 4.9 mrad/s;
    # after 60 s it has crept on to 0.62 / 0.56 of it, still at 1.3 / 2.9 mrad/s.
    config, result = _friction_run(60.0)
    traj = result.trajectory
    use = _motor_use(config, traj)
    moving = np.nonzero(np.any(np.abs(traj.qdot) >= 0.01, axis=1))[0]
    rest = moving[-1] + 1
    assert 1.0 < traj.t[rest] < 3.0
    assert np.max(use[rest:]) <= 1.0  # inside the band from then on
    at5 = int(np.searchsorted(traj.t, 5.0))
    np.testing.assert_allclose(use[at5], (0.895, 0.935), atol=1e-3)
    np.testing.assert_allclose(np.abs(traj.qdot[at5]), (1.89e-3, 4.90e-3), rtol=0.01)
    np.testing.assert_allclose(use[-1], (0.623, 0.559), atol=1e-3)
    np.testing.assert_allclose(np.abs(traj.qdot[-1]), (1.31e-3, 2.93e-3), rtol=0.01)
    # The drift metric is that creep: the mean rate over the last 10 % (54-60 s).
    m = result.metrics.joints
    for j in range(2):
        tail = traj.t >= 54.0 - 1e-9
        slope = (traj.q[-1, j] - traj.q[tail][0, j]) / (traj.t[-1] - traj.t[tail][0])
        assert m[j].drift_rate == pytest.approx(slope, rel=1e-9)
    assert 1e-3 < abs(m[0].drift_rate) < 5e-3 and 1e-3 < abs(m[1].drift_rate) < 5e-3
    frictionless = execute(dataclasses.replace(config, duration=5.0, plant=PlantPerturbation()))
    assert np.max(np.abs(np.asarray(config.q_target) - frictionless.trajectory.q[-1])) < 1e-5


def test_a_hard_friction_constraint_holds_the_arm_inside_its_dead_band():
    # friction_impedance = 0.9999 (MuJoCo's largest): the arm stops in the band and stays.
    config, result = _friction_run(20.0, friction_impedance=0.9999)
    traj = result.trajectory
    use = _motor_use(config, traj)
    at5 = int(np.searchsorted(traj.t, 5.0))
    assert np.max(np.abs(traj.qdot[at5:])) <= 1e-4  # measured 4.9e-6 rad/s
    assert np.max(use[at5:]) <= 1.0 and np.all(use[-1] > 0.85)  # at 0.896 / 0.977 of it
    np.testing.assert_allclose(traj.q[-1], traj.q[at5], rtol=0, atol=1e-4)
    assert np.all(np.abs(np.asarray(config.q_target) - traj.q[-1]) > 0.1)


# -- delay ------------------------------------------------------------------------------------


def delay_matrix(design: JointDesign, period: float, d: int) -> np.ndarray:
    """The sampled loop of one joint with its delay line, (d + 2, d + 2).

    State (θ_k, θ̇_k, v_{k−1}, …, v_{k−d}), v_j = −k1 θ_j − k2 θ̇_j computed at instant j (the
    error dynamics: θd = 0) and applied at j + d; with v held over the period T,
    θ_{k+1} = θ_k + T θ̇_k + T²/2 v_{k−d}, θ̇_{k+1} = θ̇_k + T v_{k−d}.
    """
    t, k = period, np.array([-design.k1, -design.k2])
    b = np.array([t * t / 2, t])
    a = np.zeros((d + 2, d + 2))
    a[0:2, 0:2] = [[1.0, t], [0.0, 1.0]]
    if d == 0:
        return a + np.outer(b, k)
    a[0:2, d + 1] = b  # v_{k-d}, the oldest in the line
    a[2, 0:2] = k  # v_k enters the line
    for j in range(3, d + 2):
        a[j, j - 1] = 1.0
    return a


@functools.cache
def spectral_radius(design: JointDesign, period: float, d: int) -> float:
    """Largest |root| of the loop's characteristic polynomial, two ways that must agree.

    The eigenvalues of :func:`delay_matrix`, and the roots of its characteristic polynomial
    written out, det(z^d (zI − A) + B K) / z^d = p(z) with
    p(z) = z^d (z − 1)² + (T k2 + T² k1 / 2)(z − 1) + T² k1.
    """
    eig = float(np.max(np.abs(np.linalg.eigvals(delay_matrix(design, period, d)))))
    t, k1, k2 = period, design.k1, design.k2
    p = np.zeros(d + 3)
    p[:3] = [1.0, -2.0, 1.0]  # z^d (z - 1)^2
    p[-2:] += [t * k2 + t * t * k1 / 2, -(t * k2 + t * t * k1 / 2) + t * t * k1]
    roots = float(np.max(np.abs(np.roots(p))))
    assert roots == pytest.approx(eig, abs=1e-9)
    return eig


def continuous_delay_margin(design: JointDesign) -> float:
    """φ_m / ω_c [s] of the continuous loop (k2 s + k1) / s², the first guess of d* T."""
    wc = np.sqrt((design.k2**2 + np.sqrt(design.k2**4 + 4 * design.k1**2)) / 2)
    return float(np.arctan2(design.k2 * wc, design.k1) / wc)


def largest_stable_delay(design: JointDesign, period: float) -> int:
    """The d with every root inside the unit circle and some outside at d + 1.

    Searched from the continuous margin less half a period for the hold (the stable delays
    of this loop are 0..d*: more delay only takes phase away).
    """
    d = max(0, round(continuous_delay_margin(design) / period - 0.5))
    if spectral_radius(design, period, d) < 1.0:
        while spectral_radius(design, period, d + 1) < 1.0:
            d += 1
        return d
    while spectral_radius(design, period, d - 1) >= 1.0:
        d -= 1
    return d - 1


# d* [control periods] of the paper's design (ζ = √2/2), from the roots: about the continuous
# loop's delay margin, 65.5° of phase margin at 6.2 rad/s (w0 = 4), i.e. 0.18 s, and half of it
# at w0 = 8.
D_STAR = {(4.0, 0.01): 17, (8.0, 0.01): 8, (4.0, 0.001): 183, (8.0, 0.001): 91}


@pytest.mark.parametrize(("w0", "period"), sorted(D_STAR))
def test_largest_stable_delay_from_the_characteristic_roots(w0, period):
    design = paper_joints(w0)[0]
    assert (design.k1, design.k2) == pytest.approx((w0**2, np.sqrt(2) * w0))
    d_star = largest_stable_delay(design, period)
    assert d_star == D_STAR[(w0, period)]
    assert (
        spectral_radius(design, period, d_star) < 1.0 < spectral_radius(design, period, d_star + 1)
    )
    # The continuous delay margin φ_m / ω_c, less half a period for the hold, is within one.
    assert abs(continuous_delay_margin(design) / period - 0.5 - d_star) < 1.0


def delayed_run(w0: float, period: float, d: int, duration: float) -> tuple[Trajectory, int]:
    """The arm at 1 ms physics steps, v held over each control period (exactly θ̈ = v)."""
    every = round(period / 1e-3)
    config = RunConfig(
        joints=paper_joints(w0),
        duration=duration,
        q0=PAPER_Q0,
        q_target=PAPER_QD,
        control_every=every,
        hold="synthetic",
        disturbances=Disturbances(delay=d),
    )
    try:
        return execute(config).trajectory, every
    except SimulationDiverged as exc:  # pragma: no cover - a diverged run is also unstable
        return exc.trajectory, every


# (w0, period, duration [s]): long enough for the slowest, |z| = 1.00001 per 1 ms period at
# w0 = 4, d* + 1 = 184, to grow by 9 % between the second and the last quarter.
SIMULATED = [(4.0, 0.01, 16.0), (8.0, 0.01, 8.0), (4.0, 0.001, 16.0), (8.0, 0.001, 16.0)]


@pytest.mark.parametrize(("w0", "period", "duration"), SIMULATED)
@pytest.mark.parametrize("side", [-1, +1])
def test_arm_is_stable_below_the_largest_delay_and_unstable_above(w0, period, duration, side):
    design = paper_joints(w0)[0]
    d = D_STAR[(w0, period)] + side
    traj, every = delayed_run(w0, period, d, duration)
    assert traj.complete
    # At the control instants the arm is the sampled loop, from the history the semantics
    # give (the first output held before t = 0: θ_{−j} = θ_0), to 1e-7 of its size: what is
    # left is round-off and the links' 1e-10 kg m² of rotational inertia, amplified by the loop.
    inst = traj.q[::every], traj.qdot[::every]
    t, k1, k2 = period, design.k1, design.k2
    for joint in range(2):
        theta, omega = [PAPER_Q0[joint] - PAPER_QD[joint]], [0.0]  # the error, θ − θd
        for k in range(inst[0].shape[0] - 1):
            v = -k1 * theta[max(k - d, 0)] - k2 * omega[max(k - d, 0)]
            theta.append(theta[k] + t * omega[k] + t * t / 2 * v)
            omega.append(omega[k] + t * v)
        want = np.column_stack([theta, omega])
        err = np.column_stack([inst[0][:, joint] - PAPER_QD[joint], inst[1][:, joint]])
        np.testing.assert_allclose(err, want, rtol=0, atol=1e-7 * np.max(np.abs(want)))
    # The error envelope over the last quarter against the second quarter: shrinking at
    # d* − 1, growing at d* + 1, at the largest root's rate (its log to within 5 %: the
    # other roots still add a little).
    e = np.max(np.abs(traj.q - np.asarray(PAPER_QD)), axis=1)
    n = traj.n // 4
    ratio = e[3 * n :].max() / e[n : 2 * n].max()
    rho = spectral_radius(design, period, d)
    predicted = rho ** (2 * n / every)
    assert (ratio < 1.0) if side < 0 else (ratio > 1.0)
    assert np.log(ratio) == pytest.approx(np.log(predicted), rel=0.05)


def test_the_package_finds_the_synthetic_hold_limit_the_roots_give():
    params = nominal_params()
    for (w0, period), d_star in D_STAR.items():
        joints = paper_joints(w0)
        got = delay_limit.largest_stable_delay(params, joints, PAPER_QD, period, hold="synthetic")
        assert got == d_star
        for d in (d_star - 1, d_star, d_star + 1):
            assert delay_limit.spectral_radius(
                params, joints, PAPER_QD, period, d, hold="synthetic"
            ) == pytest.approx(spectral_radius(joints[0], period, d), abs=1e-9)


# -- delay under the default torque hold -------------------------------------------------------

D_STAR_TORQUE = {(4.0, 0.01): 15, (8.0, 0.01): 8, (4.0, 0.001): 158, (8.0, 0.001): 88}


@functools.cache
def mujoco_loop_parts(w0: float, period: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Φ, Γτ, Dτ) by central differences about θd, from MuJoCo and the controller alone.

    Φ (4, 4) and Γτ (4, 2): MuJoCo's state (θ − θd, θ̇) after one control period of 1 ms RK4
    steps, from a state and a held torque about the torque that holds the arm at θd
    (``qfrc_bias`` at rest). Dτ (2, 4): the paper's controller's torque against its measured
    state, about θd.
    """
    model = build_plant()
    data = mujoco.MjData(model)
    every = round(period / model.opt.timestep)
    qd = np.asarray(PAPER_QD)
    data.qpos[:], data.qvel[:] = qd, 0.0
    mujoco.mj_forward(model, data)
    tau0 = data.qfrc_bias.copy()

    def one_period(z: np.ndarray, tau: np.ndarray) -> np.ndarray:
        mujoco.mj_resetData(model, data)
        data.qpos[:], data.qvel[:] = qd + z[:2], z[2:]
        data.ctrl[:] = tau0 + tau
        for _ in range(every):
            mujoco.mj_step(model, data)
        return np.concatenate([data.qpos - qd, data.qvel])

    ctrl = FeedbackLinearizedMPC(nominal_params(), paper_joints(w0), PAPER_QD)

    def torque(z: np.ndarray) -> np.ndarray:
        q, w = qd + z[:2], z[2:]
        return np.asarray(ctrl.control(0.0, q[0], q[1], w[0], w[1])[:2])

    eps = 1e-6
    cols = [(one_period(eps * e, np.zeros(2)) - one_period(-eps * e, np.zeros(2))) / (2 * eps)
            for e in np.eye(4)]  # fmt: skip
    phi = np.column_stack(cols)
    gamma = np.column_stack(
        [(one_period(np.zeros(4), eps * e) - one_period(np.zeros(4), -eps * e)) / (2 * eps)
         for e in np.eye(2)]
    )  # fmt: skip
    d_tau = np.column_stack([(torque(eps * e) - torque(-eps * e)) / (2 * eps) for e in np.eye(4)])
    return phi, gamma, d_tau


def torque_hold_loop(w0: float, period: float, d: int) -> np.ndarray:
    """z_(k+1) = Φ z_k + Γτ δτ_(k−d), δτ_j = Dτ z_j, from the finite differences, with its line."""
    phi, gamma, d_tau = mujoco_loop_parts(w0, period)
    if d == 0:
        return phi + gamma @ d_tau
    n = 4 + 2 * d
    a = np.zeros((n, n))
    a[:4, :4] = phi
    a[:4, n - 2 :] = gamma
    a[4:6, :4] = d_tau
    a[6:, 4 : n - 2] = np.eye(2 * d - 2)
    return a


def torque_hold_radius(w0: float, period: float, d: int) -> float:
    """Largest |root| of :func:`torque_hold_loop`."""
    return float(np.max(np.abs(np.linalg.eigvals(torque_hold_loop(w0, period, d)))))


def slowest_mode(w0: float, period: float, d: int) -> tuple[float, np.ndarray]:
    """(|z|, the state (x1, x2, ẋ1, ẋ2) of its eigenvector, scaled to 1) of the largest root."""
    roots, vectors = np.linalg.eig(torque_hold_loop(w0, period, d))
    i = int(np.argmax(np.abs(roots)))
    z = np.real(vectors[:4, i] / vectors[np.argmax(np.abs(vectors[:4, i])), i])
    return float(np.abs(roots[i])), z


@pytest.mark.parametrize(("w0", "period"), sorted(D_STAR_TORQUE))
def test_largest_stable_delay_under_the_torque_hold_from_mujocos_own_loop(w0, period):
    d_star = D_STAR_TORQUE[(w0, period)]
    below, at, above = (torque_hold_radius(w0, period, d) for d in (d_star - 1, d_star, d_star + 1))
    assert below < 1.0 and at < 1.0 < above
    params, joints = nominal_params(), paper_joints(w0)
    assert delay_limit.largest_stable_delay(params, joints, PAPER_QD, period) == d_star
    # The closed form (expm of the linearised arm, A_g = M⁻¹ ∂G/∂θ) against MuJoCo's loop.
    for d, rho in ((d_star, at), (d_star + 1, above)):
        assert delay_limit.spectral_radius(params, joints, PAPER_QD, period, d) == pytest.approx(
            rho, abs=1e-7
        )
    # Gravity at θd (link 2 upright) is what costs the margin: without it d* is the synthetic one.
    assert d_star <= D_STAR[(w0, period)]


def test_gravity_jacobian_against_finite_differences():
    from twolink_mj.plant.dynamics import gravity_jacobian

    rng = np.random.default_rng(3)
    params = ArmParams(1.3, 0.7, 1.1, 0.9, 9.81)
    for q in rng.uniform(-np.pi, np.pi, (5, 2)):
        eps = 1e-6
        cols = [(gravity(params, q + eps * e) - gravity(params, q - eps * e)) / (2 * eps)
                for e in np.eye(2)]  # fmt: skip
        fd = np.column_stack(cols)
        np.testing.assert_allclose(gravity_jacobian(params, q), fd, rtol=0, atol=1e-8)


# (w0, period, duration [s]) of the torque-hold runs, long enough that the slowest root
# (1 ms, w0 = 4: |z| = 1.0000143 at d* + 1) changes the envelope measurably.
SIMULATED_TORQUE = [(4.0, 0.01, 12.0), (8.0, 0.01, 8.0), (4.0, 0.001, 16.0), (8.0, 0.001, 16.0)]


@pytest.mark.parametrize(("w0", "period", "duration"), SIMULATED_TORQUE)
@pytest.mark.parametrize("side", [-1, +1])
def test_arm_under_the_torque_hold_decays_below_and_grows_above(w0, period, duration, side):
    # Started 1 mrad along the slowest mode (at θd it is joint 2's: gravity couples θ1 into
    # joint 2 only), so the arm stays where the linearisation holds and the largest root shows.
    d = D_STAR_TORQUE[(w0, period)] + side
    rho, z0 = slowest_mode(w0, period, d)
    z0 = 1e-3 * z0
    every = round(period / 1e-3)
    config = RunConfig(
        joints=paper_joints(w0),
        duration=duration,
        q0=(PAPER_QD[0] + z0[0], PAPER_QD[1] + z0[1]),
        qdot0=(z0[2], z0[3]),
        q_target=PAPER_QD,
        control_every=every,
        disturbances=Disturbances(delay=d),
    )
    traj = execute(config).trajectory
    assert traj.complete
    e = np.max(np.abs(traj.q - np.asarray(PAPER_QD)), axis=1)
    n = traj.n // 4
    ratio = e[3 * n :].max() / e[n : 2 * n].max()
    predicted = rho ** (2 * n / every)
    assert (ratio < 1.0) if side < 0 else (ratio > 1.0)
    assert np.log(ratio) == pytest.approx(np.log(predicted), rel=0.1)
    assert e.max() < 0.05  # it stayed near θd: the linear loop is the arm


def test_simulate_help_states_the_tested_limits(capsys):
    from twolink_mj.cli.main import main

    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    torque = (D_STAR_TORQUE[(4.0, 0.01)], D_STAR_TORQUE[(4.0, 0.001)])
    synthetic = (D_STAR[(4.0, 0.01)], D_STAR[(4.0, 0.001)])
    assert f"d* = {torque[0]} periods at 10 ms, {torque[1]} at 1 ms under --hold torque" in text
    assert f"({synthetic[0]}, {synthetic[1]} under synthetic" in text

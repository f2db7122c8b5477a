"""Analytic M, C, G against MuJoCo's own mass matrix and bias force, and their structure."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from twolink_mj.plant import dynamics
from twolink_mj.plant.mjcf import load_model
from twolink_mj.plant.params import ArmParams

N_STATES = 1200


def _states(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    q = rng.uniform(-np.pi, np.pi, (N_STATES, 2))
    qdot = rng.uniform(-6.0, 6.0, (N_STATES, 2))
    # The singular-looking configurations: arm stretched (θ2 = 0) and folded (θ2 = π).
    q[:100, 1] = 0.0
    q[100:200, 1] = np.pi
    q[200:250] = 0.0
    qdot[250:300] = 0.0
    return q, qdot


def _mujoco_quantities(model, q, qdot):
    data = mujoco.MjData(model)
    full = np.zeros((len(q), 2, 2))
    bias = np.zeros((len(q), 2))
    for i in range(len(q)):
        data.qpos[:] = q[i]
        data.qvel[:] = qdot[i]
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, full[i])
        bias[i] = data.qfrc_bias
    return full, bias


def _rel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-state relative error ||a - b|| / ||b||, with ||b|| floored at 1 (N m or kg m²)."""
    axes = tuple(range(1, a.ndim))
    return np.sqrt(np.sum((a - b) ** 2, axis=axes)) / np.maximum(
        np.sqrt(np.sum(b**2, axis=axes)), 1.0
    )


@pytest.mark.parametrize("g", [9.81, 10.0, 0.0])
def test_mass_matrix_and_bias_match_mujoco(g, rng):
    model = load_model(gravity=g)
    params = ArmParams.from_model(model)
    q, qdot = _states(rng)
    full, bias = _mujoco_quantities(model, q, qdot)
    m = dynamics.mass_matrix(params, q)
    cg = dynamics.coriolis(params, q, qdot) + dynamics.gravity(params, q)
    assert _rel(m, full).max() <= 1e-8
    assert _rel(cg, bias).max() <= 1e-8


def test_printed_coriolis_differs_from_mujoco(model, params, rng):
    q, qdot = _states(rng)
    _, bias = _mujoco_quantities(model, q, qdot)
    printed = dynamics.coriolis(params, q, qdot, "printed") + dynamics.gravity(params, q)
    moving = np.abs(np.sin(q[:, 1])) > 0.1
    assert np.median(_rel(printed, bias)[moving]) > 1e-2


def test_printed_coriolis_agrees_when_rates_are_opposite(params, rng):
    q = rng.uniform(-np.pi, np.pi, (200, 2))
    w = rng.uniform(-5, 5, 200)
    qdot = np.stack([w, -w], -1)
    np.testing.assert_allclose(
        dynamics.coriolis(params, q, qdot, "printed"),
        dynamics.coriolis(params, q, qdot, "lagrangian"),
        rtol=0,
        atol=1e-12,
    )


def test_mass_matrix_is_symmetric_positive_definite(params, rng):
    q, _ = _states(rng)
    m = dynamics.mass_matrix(params, q)
    np.testing.assert_array_equal(m, np.swapaxes(m, -1, -2))
    assert np.linalg.eigvalsh(m).min() > 0


def test_mdot_minus_2c_is_skew_symmetric(params, rng):
    q, qdot = _states(rng)
    eps = 1e-6
    mdot = (
        dynamics.mass_matrix(params, q + eps * qdot) - dynamics.mass_matrix(params, q - eps * qdot)
    ) / (2 * eps)
    n = mdot - 2.0 * dynamics.coriolis_matrix(params, q, qdot)
    assert np.abs(n + np.swapaxes(n, -1, -2)).max() < 1e-7
    # The matrix form reproduces the vector.
    cvec = (dynamics.coriolis_matrix(params, q, qdot) @ qdot[..., None])[..., 0]
    np.testing.assert_allclose(cvec, dynamics.coriolis(params, q, qdot), atol=1e-12)


def test_forward_kinematics_matches_mujoco_bodies(model, params, rng):
    q = rng.uniform(-np.pi, np.pi, (50, 2))
    data = mujoco.MjData(model)
    elbow, tip = dynamics.forward_kinematics(params, q)
    tip_site = model.site("tip").id
    for i in range(len(q)):
        data.qpos[:] = q[i]
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(elbow[i], data.xpos[2][[0, 2]], atol=1e-12)
        np.testing.assert_allclose(tip[i], data.site_xpos[tip_site][[0, 2]], atol=1e-12)


def test_inverse_and_forward_dynamics_are_inverse(params, rng):
    q, qdot = _states(rng)
    qddot = rng.normal(0, 10, q.shape)
    tau = dynamics.inverse_dynamics(params, q, qdot, qddot)
    np.testing.assert_allclose(dynamics.forward_dynamics(params, q, qdot, tau), qddot, atol=1e-9)


def _energy_drift(q0, dt: float, duration: float = 10.0) -> float:
    model = load_model(timestep=dt, integrator="rk4")
    params = ArmParams.from_model(model)
    data = mujoco.MjData(model)
    data.qpos[:] = q0
    n = round(duration / dt)
    qs = np.empty((n, 2))
    ws = np.empty((n, 2))
    for k in range(n):
        mujoco.mj_step(model, data)
        qs[k] = data.qpos
        ws[k] = data.qvel
    assert data.time == pytest.approx(duration)
    e0 = dynamics.energy(params, np.asarray(q0, float), np.zeros(2))
    return float(np.abs(dynamics.energy(params, qs, ws) - e0).max())


def test_uncontrolled_energy_drift_is_tiny():
    # A 60-degree swing below the horizontal, released from rest: rates up to about 6 rad/s.
    assert _energy_drift((np.pi - 1.0, 0.5), dt=0.002) < 1e-7


def test_energy_drift_shrinks_at_fourth_order():
    # The paper's start pose falling freely is violent (rates up to about 20 rad/s); RK4's
    # energy error there is about 1e-6 J at 2 ms and must fall by about 2^4 when dt halves.
    coarse = _energy_drift((np.pi / 2, -np.pi / 2), dt=0.002, duration=5.0)
    fine = _energy_drift((np.pi / 2, -np.pi / 2), dt=0.001, duration=5.0)
    assert 8.0 < coarse / fine < 32.0


@pytest.mark.parametrize("variant", ["lagrangian", "printed"])
def test_float_terms_equal_the_batched_functions(params, rng, variant):
    q, qdot = _states(rng)
    terms = dynamics.float_terms(params, variant)
    got = np.array([terms(*q[i], *qdot[i]) for i in range(len(q))])
    m = dynamics.mass_matrix(params, q)
    bias = dynamics.coriolis(params, q, qdot, variant) + dynamics.gravity(params, q)
    np.testing.assert_allclose(got[:, 0:3], m[:, [0, 0, 1], [0, 1, 1]], rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(got[:, 3:5], bias, rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("variant", ["lagrangian", "printed"])
def test_fused_inverse_dynamics_is_bit_identical_to_m_v_plus_bias(params, rng, variant):
    # The loop's fused τ = M v + C + G must not move a single bit against the unfused terms
    # (the golden trajectories depend on it), and must equal the batched M v + C + G.
    q, qdot = _states(rng)
    v = rng.uniform(-50.0, 50.0, q.shape)
    terms = dynamics.float_terms(params, variant)
    fused = dynamics.float_inverse_dynamics(params, variant)
    for i in range(len(q)):
        m11, m12, m22, b1, b2 = terms(*q[i], *qdot[i])
        v1, v2 = v[i]
        assert fused(*q[i], *qdot[i], v1, v2) == (
            m11 * v1 + m12 * v2 + b1,
            m12 * v1 + m22 * v2 + b2,
        )
    m = dynamics.mass_matrix(params, q)
    bias = dynamics.coriolis(params, q, qdot, variant) + dynamics.gravity(params, q)
    got = np.array([fused(*q[i], *qdot[i], *v[i]) for i in range(len(q))])
    np.testing.assert_allclose(got, np.einsum("nij,nj->ni", m, v) + bias, rtol=1e-12, atol=1e-10)

"""The disturbance observer: its error obeys the designed poles, the Kalman gain is the filter's
limit, and at rest its d̂ is minus the held v."""

from __future__ import annotations

import cmath

import numpy as np
import pytest

from twolink_mj.control.observer import DisturbanceObserver, ObserverDesign, transition
from twolink_mj.errors import ConfigError

T = 1e-3


def _parabola(n: int, v: float, d: float, q0: float, w0: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact (θ, θ̇) of θ̈ = v + d at t_k = k T, the closed form of a constant acceleration."""
    t = np.arange(n) * T
    return q0 + w0 * t + 0.5 * (v + d) * t * t, w0 + (v + d) * t


@pytest.mark.parametrize(
    "poles", [(-20.0, -20.0, -20.0), (-10.0, -30.0, -60.0), (-15 + 10j, -15 - 10j, -40.0)]
)
def test_estimation_error_obeys_the_characteristic_polynomial_of_the_poles(poles):
    # Cayley-Hamilton: every error component satisfies e_{k+3} = s1 e_{k+2} - s2 e_{k+1} + s3 e_k
    # with s1, s2, s3 the elementary symmetric functions of z_i = exp(s_i T), from the poles alone.
    z = [cmath.exp(s * T) for s in poles]
    s1 = sum(z).real
    s2 = (z[0] * z[1] + z[0] * z[2] + z[1] * z[2]).real
    s3 = (z[0] * z[1] * z[2]).real
    v, d = 2.0, -3.0
    n = 400
    q, w = _parabola(n, v, d, 0.4, -1.0)
    obs = DisturbanceObserver(ObserverDesign.from_poles(poles))
    obs.reset((0.0, 0.0), (0.5, 0.5))  # θ̇̂ and d̂ wrong at the start
    err = np.empty((n, 3))
    for k in range(n):
        est = obs.update(k * T, q[k], q[k])
        obs.hold(v, v)
        err[k] = (est.q[0] - q[k], est.qdot[0] - w[k], est.d[0] - d)
    assert np.max(np.abs(err[0])) > 1.0
    rec = s1 * err[2:-1] - s2 * err[1:-2] + s3 * err[:-3]
    np.testing.assert_allclose(err[3:], rec, rtol=0, atol=1e-9 * np.max(np.abs(err)))


def test_placed_poles_are_the_eigenvalues_of_the_error_map():
    design = ObserverDesign.from_poles((-10.0, -30.0, -60.0))
    eig = np.sort(np.linalg.eigvals(design.error_matrix(T)).real)
    np.testing.assert_allclose(eig, np.sort(np.exp(np.array([-10.0, -30.0, -60.0]) * T)), rtol=1e-9)


def test_kalman_gain_is_the_limit_of_the_kalman_filter_recursion():
    design = ObserverDesign.kalman(accel_std=2.0, disturbance_rate_std=5.0, measurement_std=1e-3)
    a, b = transition(T)
    c = np.array([1.0, 0.0, 0.0])
    q = 4.0 * np.outer(b, b)
    q[2, 2] += 25.0 * T
    r = 1e-6
    p = np.eye(3)
    for _ in range(20_000):
        gain = p @ c / (c @ p @ c + r)
        p = a @ (p - np.outer(gain, c @ p)) @ a.T + q
    np.testing.assert_allclose(design.gain(T), p @ c / (c @ p @ c + r), rtol=1e-6)
    assert np.all(np.abs(np.linalg.eigvals(design.error_matrix(T))) < 1.0)


@pytest.mark.parametrize(
    "design",
    [
        ObserverDesign(),
        ObserverDesign.kalman(accel_std=1, disturbance_rate_std=1, measurement_std=1e-3),
    ],
)
def test_at_rest_the_estimate_is_minus_the_held_v(design):
    obs = DisturbanceObserver(design)
    obs.reset((0.0, 0.0), (0.0, 0.0))
    for k in range(5000):
        obs.update(k * T, 0.7, -0.2)
        obs.hold(1.25, -4.0)
    est = obs.estimate
    assert est.d == pytest.approx((-1.25, 4.0), abs=1e-9)
    assert est.q == pytest.approx((0.7, -0.2), abs=1e-12)
    assert est.qdot == pytest.approx((0.0, 0.0), abs=1e-9)


def test_a_varying_interval_gets_its_own_gain():
    obs = DisturbanceObserver()
    assert obs.gain(1e-3) != obs.gain(2e-3)
    assert obs.gain(1e-3) is obs.gain(1e-3 + 1e-15)


@pytest.mark.parametrize(
    "poles, match",
    [
        ((-1.0, -2.0), "exactly three"),
        ((-1.0, 2.0, -3.0), "negative real part"),
        ((-1 + 1j, -1 + 1j, -3.0), "conjugate pairs"),
        (("a", -1, -1), "three numbers"),
    ],
)
def test_bad_poles_are_refused(poles, match):
    with pytest.raises(ConfigError, match=match):
        ObserverDesign.from_poles(poles)


def test_bad_weights_and_a_stalled_clock_are_refused():
    with pytest.raises(ConfigError, match="measurement_std"):
        ObserverDesign.kalman(accel_std=1.0, disturbance_rate_std=1.0, measurement_std=0.0)
    with pytest.raises(ConfigError, match="kind"):
        ObserverDesign(kind="luenberger")
    obs = DisturbanceObserver()
    obs.update(0.5, 0.0, 0.0)
    with pytest.raises(ConfigError, match="advance in time"):
        obs.update(0.5, 0.0, 0.0)

"""Eq. 15 gains against a direct minimization of J; the (ζ, w0) tuning of eqs. 20-21."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from twolink_mj.control.design import (
    ZETA_PAPER,
    design_from_gains,
    design_from_horizon,
    design_from_spec,
    gains,
    horizon_roots,
)
from twolink_mj.errors import ConfigError


def _cost(v, theta, omega, target, h, rho):
    """J = e²(t+h) + ρ ė²(t+h) with v held over [t, t+h] (eqs. 11-14)."""
    theta_h = theta + h * omega + 0.5 * h * h * v
    omega_h = omega + h * v
    return (target - theta_h) ** 2 + rho * omega_h**2


def test_gains_minimize_the_one_step_cost(rng):
    for _ in range(200):
        h = rng.uniform(0.05, 2.0)
        rho = rng.choice([0.0, rng.uniform(0, 0.5)])
        theta, omega, target = rng.uniform(-3, 3, 3)
        k1, k2, k3 = gains(h, rho)
        v_law = k3 * target - k1 * theta - k2 * omega
        scale = 1 + abs(v_law)
        res = minimize_scalar(
            lambda v, x=(theta, omega, target, h, rho): _cost(v, *x),
            bracket=(v_law - scale, v_law + scale),
            tol=1e-14,
        )
        assert res.x == pytest.approx(v_law, rel=1e-6, abs=1e-6)


def test_designed_loop_has_the_requested_characteristic_polynomial(rng):
    for _ in range(200):
        w0 = rng.uniform(0.2, 20.0)
        zeta = rng.uniform(ZETA_PAPER, 3.0)
        d = design_from_spec(w0, zeta)
        closed_loop = np.array([[0.0, 1.0], [-d.k1, -d.k2]])
        got = np.sort_complex(np.linalg.eigvals(closed_loop))
        want = np.sort_complex(np.roots([1.0, 2 * zeta * w0, w0 * w0]).astype(complex))
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-9 * w0)
        assert d.rho >= 0 and d.h > 0


@pytest.mark.parametrize(("w0", "h_printed"), [(1, 1.414), (4, 0.354), (8, 0.177), (9, 0.157)])
def test_paper_designs_have_rho_exactly_zero(w0, h_printed):
    d = design_from_spec(w0)
    assert round(d.h, 3) == h_printed
    assert d.h == pytest.approx(math.sqrt(2) / w0, rel=1e-15)
    assert d.rho == 0.0


def test_both_roots_are_reported_and_only_one_is_valid():
    lo, hi = horizon_roots(4.0, 0.9)
    for r in (lo, hi):  # each root satisfies eq. 21 and eq. 20
        assert 16 * r.h**2 - 4 * 0.9 * 4 * r.h + 2 == pytest.approx(0, abs=1e-12)
        assert r.rho == pytest.approx((2 - (4 * r.h) ** 2) / (4 * 16), abs=1e-15)
    assert lo.valid and lo.rho > 0
    assert not hi.valid and hi.rho < 0


def test_double_root_at_zeta_sqrt2_over_2():
    lo, hi = horizon_roots(4.0, ZETA_PAPER)
    assert lo.h == hi.h and lo.rho == hi.rho == 0.0


def test_joints_can_have_different_designs():
    a, b = design_from_spec(4.0), design_from_spec(8.0, 0.8)
    assert a.k1 == pytest.approx(16) and b.k1 == pytest.approx(64)
    assert b.damping_ratio == pytest.approx(0.8)


def test_horizon_and_gains_inputs_round_trip():
    d = design_from_horizon(0.3, 0.01)
    back = design_from_gains(d.k1, d.k2)
    assert back.h == pytest.approx(0.3) and back.rho == pytest.approx(0.01)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: design_from_spec(0.0), r"w0 = 0 must be > 0"),
        (lambda: design_from_spec(-4.0), r"w0 = -4 must be > 0"),
        (lambda: design_from_spec(4.0, 0.5), r"zeta = 0.5 makes the horizon h complex"),
        (lambda: design_from_spec(float("nan")), r"w0 = nan is not finite"),
        (lambda: design_from_horizon(0.3, -1e-3), r"rho = -0.001 must be >= 0"),
        (lambda: design_from_horizon(0.0, 0.0), r"h = 0 must be > 0"),
        (lambda: design_from_horizon(float("inf"), 0.0), r"h = inf is not finite"),
    ],
)
def test_bad_designs_are_refused_with_the_value(call, match):
    with pytest.raises(ConfigError, match=match):
        call()

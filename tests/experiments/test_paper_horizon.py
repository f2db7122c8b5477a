"""The horizons and weights of Table I: printed h to its digits, ρ = 0 at the double root."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twolink_mj.control.design import ZETA_PAPER
from twolink_mj.experiments.paper.horizon import PRINTED, horizon_study, rho_eq20
from twolink_mj.experiments.paper.table1 import load_published, truncated


@pytest.fixture(scope="module")
def study():
    return horizon_study(load_published())


def test_h_matches_printed_digits_and_rho_is_zero(study):
    pub = load_published()
    for i, w0 in enumerate(study.w0s):
        assert truncated(study.h[i], 2) == pub.row(w0).h
        assert study.h[i] == pytest.approx(math.sqrt(2) / w0, rel=1e-15)
        assert study.rho[i] == 0.0
        # k1 = w0², k2 = 2 ζ w0 of the designed second-order loop.
        assert study.k1[i] == pytest.approx(w0 * w0, rel=1e-14)
        assert study.k2[i] == pytest.approx(2 * ZETA_PAPER * w0, rel=1e-14)
    assert all(study.h_cut_matches)
    assert not all(study.h_rounded_matches)  # 0.1768 would round to 0.18
    assert study.double_root


def test_eq21_has_a_double_root_in_exact_terms(study):
    for w0, h in zip(study.w0s, study.h, strict=True):
        # Both eq. 21 and its derivative vanish at h: a double root.
        assert w0**2 * h**2 - 4 * ZETA_PAPER * w0 * h + 2 == pytest.approx(0.0, abs=1e-14)
        assert 2 * w0**2 * h - 4 * ZETA_PAPER * w0 == pytest.approx(0.0, abs=1e-12)
        assert abs(rho_eq20(w0, h)) < 1e-15


def test_printed_rho_scale_like_root_finder_residue(study):
    pub = load_published()
    scaled = np.array([pub.row(w0).rho * w0**2 for w0 in study.w0s])
    # δ = ρ w0² is a relative error of order √ε in h, for every design.
    assert np.all((scaled > 1e-8) & (scaled < 2 * math.sqrt(np.finfo(float).eps)))
    # Rounding h to its printed digits is not where the printed ρ come from.
    assert not any(study.candidate(PRINTED).matches)
    assert min(abs(r) for r in study.candidate(PRINTED).rho) > 1e-4

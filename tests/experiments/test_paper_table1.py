"""Our Table I against the printed one (package data), under the g that fits it."""

from __future__ import annotations

import math

import pytest

from twolink_mj.experiments.paper.runs import PAPER_W0S, run_designs
from twolink_mj.experiments.paper.table1 import (
    FIELDS,
    OVERSHOOT_ATOL,
    TORQUE_KEYS,
    compare,
    load_published,
    torque_tolerance,
    truncated,
    truncated_significant,
)

# The two cells the errata reports as misses (ours − printed, [N m]); every other torque cell
# must be within tolerance.
KNOWN_MISSES = {("tau2_min", 4.0), ("tau2_max", 4.0)}


@pytest.fixture(scope="module")
def published():
    return load_published()


@pytest.fixture(scope="module")
def rows_g10():
    return [r.row for r in run_designs(PAPER_W0S, 10.0)]


def test_package_table_is_the_printed_one(published):
    assert published.w0s == PAPER_W0S
    assert len(FIELDS) == 11
    # Spot checks against the paper's Table I and Sec. IV as printed.
    assert published.row(4.0).tau1_min == -120.50
    assert published.row(9.0).rho == 1.66e-10
    assert published.chosen["k1"] == 15.99 and published.chosen["k2"] == 5.65
    with pytest.raises(KeyError, match="w0 = 5"):
        published.row(5.0)


def test_cutting_is_not_rounding():
    assert truncated(0.35355, 2) == 0.35
    assert truncated(0.17678, 2) == 0.17
    assert truncated(0.35, 2) == 0.35  # 0.35 * 100 is 34.999...96 in floating point
    assert truncated(-422.0178, 2) == -422.01
    assert truncated_significant(1.825012e-8, 3) == pytest.approx(1.82e-8, rel=1e-12)
    assert truncated_significant(0.0, 3) == 0.0


def test_torque_extrema_match_under_g10(published, rows_g10):
    cells = [c for c in compare(published, rows_g10, 10.0) if c.key in TORQUE_KEYS]
    assert len(cells) == 16
    for c in cells:
        if (c.key, c.w0) in KNOWN_MISSES:
            # The misses stay small and on the side of a peak read off a coarse grid.
            assert not c.within
            assert abs(c.published) < abs(c.ours)
            assert abs(c.relative) < 0.025, c
        else:
            assert abs(c.difference) <= torque_tolerance(c.published), c
            assert c.within


def test_min_tau1_tells_the_two_gravities_apart(published, rows_g10):
    rows_g981 = [r.row for r in run_designs(PAPER_W0S, 9.81)]
    for ours10, ours981 in zip(rows_g10, rows_g981, strict=True):
        printed = published.row(ours10.w0).tau1_min
        # τ1(0) = -2π k1 - 2g: g = 10 lands within 0.25 N m, g = 9.81 is 0.38 N m off or more.
        assert abs(ours10.tau1_min - printed) < 0.25
        assert abs(ours981.tau1_min - printed) > 0.25
        assert ours981.tau1_min - ours10.tau1_min == pytest.approx(2 * 0.19, abs=1e-9)


def test_overshoot_column_is_100_times_radians(published, rows_g10):
    for row in rows_g10:
        pub = published.row(row.w0)
        assert row.overshoot1 == pytest.approx(pub.overshoot1, abs=OVERSHOOT_ATOL)
        assert row.overshoot2 == pytest.approx(pub.overshoot2, abs=OVERSHOOT_ATOL)
        # Not a percentage of the π step: that would read 4.32.
        overshoot_rad = row.overshoot1 / 100
        assert 100 * overshoot_rad / math.pi == pytest.approx(4.32, abs=0.01)


def test_settling_column_with_a_band_of_005_rad(published, rows_g10):
    for row in rows_g10:
        pub = published.row(row.w0)
        assert row.settle1 == pytest.approx(pub.settle1, abs=0.01)
        assert row.settle2 == pytest.approx(pub.settle2, abs=0.01)

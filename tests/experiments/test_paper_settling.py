"""Settling-time candidates: which definition reproduces Table I's column."""

from __future__ import annotations

import math

import pytest

from twolink_mj.experiments.paper.runs import PAPER_W0S, run_designs
from twolink_mj.experiments.paper.settling import (
    BANDS,
    BASE_RUN,
    HORIZON_SAMPLED,
    settling_candidates,
    variant_runs,
)
from twolink_mj.experiments.paper.table1 import load_published


@pytest.fixture(scope="module")
def candidates():
    # Slow by nature: the four designs and their sampled and digital variants, the closed
    # loops that Table I's settling column is read from, once for the module.
    published = load_published()
    runs = run_designs(PAPER_W0S, 10.0)
    found = settling_candidates(published, runs, variant_runs(PAPER_W0S, 10.0))
    return {(c.band, c.run): c for c in found}


def test_005_rad_band_reproduces_the_column(candidates):
    c = candidates[(BANDS["abs005"].name, BASE_RUN)]
    assert c.reproduces and c.worst <= 0.01


def test_textbook_bands_do_not(candidates):
    step5 = candidates[(BANDS["step5"].name, BASE_RUN)]
    # ±5 % of the step: 0.73 s at w0 = 4 where the paper prints 1.55 s.
    assert step5.times[1][0] == pytest.approx(0.732, abs=0.002)
    for key in ("step5", "final5", "step2", "final2", "step1"):
        assert not candidates[(BANDS[key].name, BASE_RUN)].reproduces, key


def test_controller_sampled_at_its_horizon_never_settles(candidates):
    for key in ("step5", "abs005"):
        c = candidates[(BANDS[key].name, HORIZON_SAMPLED)]
        assert all(math.isnan(t) for ts in c.times for t in ts)
        assert c.worst == math.inf and not c.reproduces

"""The printed Coriolis vector: exact on the paper's maneuver, visibly wrong off it."""

from __future__ import annotations

import pytest

from twolink_mj.experiments.paper.coriolis import ASYMMETRIC_Q0, ASYMMETRIC_QD, paper_and_asymmetric


@pytest.fixture(scope="module")
def ablations():
    return paper_and_asymmetric()


def test_no_departure_on_the_papers_maneuver(ablations):
    paper, _ = ablations
    assert paper.symmetry < 1e-8  # θ̇2 = -θ̇1 throughout
    assert max(paper.departure) < 1e-9
    assert max(paper.torque_departure) < 1e-7


def test_departure_on_an_asymmetric_maneuver(ablations):
    _, asym = ablations
    assert (asym.q0, asym.qd) == (ASYMMETRIC_Q0, ASYMMETRIC_QD)
    assert asym.symmetry > 0.1
    # The derived C linearizes exactly (the sampled-data linear loop is matched to round-off);
    # the printed one leaves a millimetre-scale tracking error on joint 2.
    assert max(asym.tracking_derived) < 1e-8
    assert asym.departure[1] > 1e-3
    assert max(asym.tracking_printed) > 1e5 * max(asym.tracking_derived)
    assert max(asym.torque_departure) > 0.05

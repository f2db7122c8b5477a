"""The per-call log that controllers keep."""

from __future__ import annotations

from twolink_mj.control.log import ControlLog


def test_freeze_keeps_one_entry_per_call_and_counts_failures():
    log = ControlLog()
    log.append(1e-5, "solved", (True, False), iterations=12)
    log.append(2e-5, "infeasible", (False, False), fallback=True)
    log.append(3e-6, "inactive", (False, True))
    rec = log.freeze()
    assert rec.n == 3
    assert rec.at_limit.tolist() == [[True, False], [False, False], [False, True]]
    assert rec.fallback.tolist() == [False, True, False]
    assert rec.iterations.tolist() == [12, 0, 0]
    assert rec.failures() == 1
    assert rec.status_counts() == {"solved": 1, "infeasible": 1, "inactive": 1}
    log.clear()
    assert log.freeze().n == 0 and log.freeze().at_limit.shape == (0, 2)

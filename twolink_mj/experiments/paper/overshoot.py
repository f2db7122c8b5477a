"""What Table I's "overshoot in %" column measures.

For ζ = √2/2 the ideal loop overshoots by exp(-πζ/√(1-ζ²)) = e^-π = 4.32 % of the step, at
every w0. The step of the paper's maneuver is π rad, so the overshoot is π e^-π = 0.1358 rad:
the printed 13.58 is that number in rad, times 100, not a percentage of anything.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

from twolink_mj.control.design import ZETA_PAPER
from twolink_mj.experiments.paper.runs import DesignRun
from twolink_mj.experiments.paper.table1 import PublishedTable
from twolink_mj.sim.metrics import overshoot


def ideal_overshoot_fraction(zeta: float = ZETA_PAPER) -> float:
    """Overshoot of the ideal second-order loop as a fraction of the step."""
    return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))


@dataclasses.dataclass(frozen=True)
class OvershootReading:
    """One design's overshoot in every unit the column could be in.

    Attributes:
        w0: the design [rad/s].
        printed: the printed cells (θ1, θ2).
        rad: our overshoot (θ1, θ2) [rad].
        pct_step: the same in % of the step |θd - θ0|.
        pct_final: the same in % of the final value |θd|.
        digital_rad: with τ held for 1 ms instead (θ1, θ2) [rad].
    """

    w0: float
    printed: tuple[float, float]
    rad: tuple[float, float]
    pct_step: tuple[float, float]
    pct_final: tuple[float, float]
    digital_rad: tuple[float, float]


def _overshoots(run: DesignRun) -> tuple[float, float]:
    traj = run.result.trajectory
    q = traj.q
    vals = [overshoot(q[:, j], float(q[0, j]), float(traj.q_target[0, j])) for j in range(2)]
    return vals[0], vals[1]


def overshoot_readings(
    published: PublishedTable, runs: Sequence[DesignRun], digital: Sequence[DesignRun]
) -> tuple[OvershootReading, ...]:
    """Each design's overshoot in rad, % of step and % of final value, beside the print."""
    out = []
    for run, dig in zip(runs, digital, strict=True):
        cfg = run.result.config
        rad = _overshoots(run)
        steps = [abs(cfg.q_target[j] - cfg.q0[j]) for j in range(2)]
        finals = [abs(cfg.q_target[j]) for j in range(2)]
        pub = published.row(run.w0)
        out.append(
            OvershootReading(
                w0=run.w0,
                printed=(pub.overshoot1, pub.overshoot2),
                rad=rad,
                pct_step=(100 * rad[0] / steps[0], 100 * rad[1] / steps[1]),
                pct_final=(100 * rad[0] / finals[0], 100 * rad[1] / finals[1]),
                digital_rad=_overshoots(dig),
            )
        )
    return tuple(out)

"""Which settling-time definition reproduces Table I's "tr ±5 %" column.

A candidate is a band (its half-width from the step size |θd - θ0| and the final value |θd|)
applied to one kind of run: the continuous linearization the table is built from, the ideal
linear loop in closed form, a digital controller holding τ for 1 ms, and controllers sampled
with period h (the MPC's own horizon, v held over it) or with 10 ms and 50 ms (τ held).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from twolink_mj.experiments.paper.runs import DesignRun, Runner, paper_config
from twolink_mj.experiments.paper.table1 import (
    PAPER_SETTLING_HALFWIDTH,
    SETTLING_ATOL,
    PublishedTable,
)
from twolink_mj.runs.config import RunConfig, execute
from twolink_mj.sim.linear_reference import continuous_response
from twolink_mj.sim.metrics import settling_time
from twolink_mj.sim.trajectory import Trajectory

# Sample spacing of the closed-form reference [s]: fine enough for 0.001 s settling times.
_CLOSED_FORM_DT = 1e-4


@dataclasses.dataclass(frozen=True)
class Band:
    """A settling band.

    Attributes:
        name: how the errata names it.
        halfwidth: maps (step size |θd - θ0| [rad], final value |θd| [rad]) to the half-width.
    """

    name: str
    halfwidth: Callable[[float, float], float]


BANDS: dict[str, Band] = {
    "step5": Band("±5 % of the step |θd − θ0|", lambda step, final: 0.05 * step),
    "final5": Band("±5 % of the final value |θd|", lambda step, final: 0.05 * final),
    "step2": Band("±2 % of the step", lambda step, final: 0.02 * step),
    "final2": Band("±2 % of the final value", lambda step, final: 0.02 * final),
    "step1": Band("±1 % of the step", lambda step, final: 0.01 * step),
    "abs005": Band(
        f"±{PAPER_SETTLING_HALFWIDTH:g} rad (“5 %” read as 0.05 rad)",
        lambda step, final: PAPER_SETTLING_HALFWIDTH,
    ),
}


@dataclasses.dataclass(frozen=True)
class SettlingCandidate:
    """Settling times of one (band, kind of run) beside the printed column.

    Attributes:
        band: the band's name.
        run: the kind of run.
        times: per design, (θ1, θ2) [s]; NaN where the run never settles.
        published: per design, the printed settling time [s] (both joints print alike).
    """

    band: str
    run: str
    times: tuple[tuple[float, float], ...]
    published: tuple[float, ...]

    @property
    def worst(self) -> float:
        """Largest |ours - printed| over designs and joints [s]; inf if a run never settles."""
        d = [abs(t - p) for ts, p in zip(self.times, self.published, strict=True) for t in ts]
        return math.inf if any(not math.isfinite(x) for x in d) else max(d)

    @property
    def reproduces(self) -> bool:
        """True if every cell is within the printed precision (0.01 s)."""
        return self.worst <= SETTLING_ATOL


def _times(traj: Trajectory, band: Band) -> tuple[float, float]:
    out = []
    for j in range(2):
        y = traj.q[:, j]
        target = float(traj.q_target[0, j])
        hw = band.halfwidth(abs(target - float(y[0])), abs(target))
        out.append(settling_time(traj.t, y, target, hw))
    return out[0], out[1]


def _closed_form_response(run: DesignRun) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The ideal linear loop of ``run``'s design: times [s], (n,), and θ [rad], (n, 2)."""
    cfg = run.result.config
    t = np.arange(round(cfg.duration / _CLOSED_FORM_DT) + 1, dtype=np.float64) * _CLOSED_FORM_DT
    q, _ = continuous_response(cfg.joints, cfg.q_target, cfg.q0, cfg.qdot0, t)
    return t, q


def _closed_form(
    run: DesignRun, response: tuple[NDArray[np.float64], NDArray[np.float64]], band: Band
) -> tuple[float, float]:
    cfg = run.result.config
    t, q = response
    out = []
    for j in range(2):
        target = cfg.q_target[j]
        hw = band.halfwidth(abs(target - cfg.q0[j]), abs(target))
        out.append(settling_time(t, q[:, j], target, hw))
    return out[0], out[1]


BASE_RUN = "continuous linearization (τ = M v + C + G at every RK4 stage), 1 ms"
CLOSED_FORM = "ideal linear loop, closed form"
DIGITAL_1MS = "digital: τ held 1 ms"
HORIZON_SAMPLED = "sampled with period h, v held over h"

# The bands tried on each kind of run besides the base one (which gets all of them).
VARIANT_BANDS: dict[str, tuple[str, ...]] = {
    CLOSED_FORM: ("step5", "final5", "abs005"),
    DIGITAL_1MS: ("step5", "abs005"),
    HORIZON_SAMPLED: ("step5", "abs005"),
    "digital: τ held 10 ms": ("step5", "final5", "abs005"),
    "digital: τ held 50 ms": ("step5", "final5", "abs005"),
}
_DIGITAL_PERIODS = {DIGITAL_1MS: 1e-3, "digital: τ held 10 ms": 1e-2, "digital: τ held 50 ms": 5e-2}


def _horizon_config(w0: float, gravity: float) -> RunConfig:
    """The controller sampled with its own horizon h, v held over it (the MPC's premise)."""
    h = paper_config(w0, gravity).joints[0].h
    # A timestep that divides h exactly, near the MJCF's 1 ms, so that the period is h.
    steps = max(1, round(h / 1e-3))
    return paper_config(w0, gravity, timestep=h / steps, control_every=steps)


def _digital_config(w0: float, gravity: float, period: float) -> RunConfig:
    """A digital controller holding τ for ``period`` [s] (a multiple of the 1 ms timestep)."""
    every = max(1, round(period / 1e-3))
    return paper_config(w0, gravity, hold="torque", control_every=every)


def variant_configs(w0s: Sequence[float], gravity: float) -> dict[str, tuple[RunConfig, ...]]:
    """The runs :func:`variant_runs` makes, by kind, one per design each."""
    out = {
        kind: tuple(_digital_config(w, gravity, period) for w in w0s)
        for kind, period in _DIGITAL_PERIODS.items()
    }
    out[HORIZON_SAMPLED] = tuple(_horizon_config(w, gravity) for w in w0s)
    return out


def variant_runs(
    w0s: Sequence[float], gravity: float, *, run: Runner = execute
) -> dict[str, tuple[DesignRun, ...]]:
    """The simulated variants of :data:`VARIANT_BANDS`, one run per design each."""
    return {
        kind: tuple(DesignRun(w, gravity, run(c)) for w, c in zip(w0s, configs, strict=True))
        for kind, configs in variant_configs(w0s, gravity).items()
    }


def settling_candidates(
    published: PublishedTable,
    runs: Sequence[DesignRun],
    variants: dict[str, tuple[DesignRun, ...]],
) -> tuple[SettlingCandidate, ...]:
    """Every candidate definition, on ``runs`` and on the variants, in the errata's order.

    Args:
        published: the printed table.
        runs: the reproduction's runs (one g), one per design, in the table's order.
        variants: :func:`variant_runs` for the same designs and g.
    """
    printed = tuple(published.row(r.w0).settle1 for r in runs)
    # One closed-form response per design, read by each of its bands.
    closed = {id(r): _closed_form_response(r) for r in runs}

    def times(kind: str, run: DesignRun, band: Band) -> tuple[float, float]:
        if kind == CLOSED_FORM:
            return _closed_form(run, closed[id(run)], band)
        return _times(run.result.trajectory, band)

    sims = {BASE_RUN: tuple(runs), CLOSED_FORM: tuple(runs), **variants}
    bands = {BASE_RUN: tuple(BANDS), **VARIANT_BANDS}
    return tuple(
        SettlingCandidate(
            BANDS[b].name, kind, tuple(times(kind, r, BANDS[b]) for r in sims[kind]), printed
        )
        for kind in bands
        for b in bands[kind]
    )

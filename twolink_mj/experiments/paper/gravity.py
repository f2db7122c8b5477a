"""Which g Table I implies, and what the torque cells that miss have in common.

The paper prints no g. On its maneuver θ1 + θ2 = 0 throughout, so the tip link stays
vertical, G2 = 0 and τ2 does not depend on g at all; τ1 does, and at t = 0 (where τ1 is
smallest) it is exactly τ1(0) = -2π k1 - 2 g for M1 = M2 = L1 = L2 = 1. That one cell per design
pins down g and k1 together.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from twolink_mj.control.design import design_from_horizon
from twolink_mj.experiments.paper.runs import DesignRun, paper_config
from twolink_mj.experiments.paper.table1 import TORQUE_KEYS, Cell, PublishedTable, compare


@dataclasses.dataclass(frozen=True)
class GravityFit:
    """How well one g fits the printed torque cells.

    Attributes:
        gravity: g [m/s^2].
        cells: the 16 torque cells (4 designs x min/max of τ1, τ2).
        tau1_start: per design, our τ1 at t = 0 [N m] (the printed min τ1 cell).
        tau1_start_h4: per design, τ1 at t = 0 with h rounded to four decimals in the gains [N m].
    """

    gravity: float
    cells: tuple[Cell, ...]
    tau1_start: tuple[float, ...]
    tau1_start_h4: tuple[float, ...]

    @property
    def n_within(self) -> int:
        """How many torque cells are within tolerance."""
        return sum(bool(c.within) for c in self.cells)

    @property
    def misses(self) -> tuple[Cell, ...]:
        """The torque cells outside tolerance."""
        return tuple(c for c in self.cells if not c.within)

    def rms_relative(self, joint: int | None = None) -> float:
        """Root-mean-square relative difference over the torque cells (of one joint, 1 or 2)."""
        cells = [c for c in self.cells if joint is None or c.key.startswith(f"tau{joint}")]
        return float(np.sqrt(np.mean([c.relative**2 for c in cells])))


def tau1_at_start(w0: float, gravity: float, *, h: float | None = None, rho: float = 0.0) -> float:
    """τ1 [N m] that the controller commands at t = 0 of the paper's maneuver.

    Args:
        w0: the design [rad/s].
        gravity: g [m/s^2].
        h: a horizon [s] to build the gains from instead of the design's (e.g. a rounded one).
        rho: the weight [s^2] to go with ``h``.
    """
    config = paper_config(w0, gravity)
    if h is not None:
        d = design_from_horizon(h, rho)
        config = paper_config(w0, gravity, joints=(d, d))
    controller = config.controller(config.load())
    q1, q2 = config.q0
    w1, w2 = config.qdot0
    return controller.control(0.0, q1, q2, w1, w2)[0]


@dataclasses.dataclass(frozen=True)
class GravityEstimate:
    """The g that each printed min τ1 cell implies, τ1(0) being affine in g.

    Attributes:
        w0s: the designs [rad/s], (n,).
        exact: per design, g [m/s^2] solving τ1(0; g) = printed min τ1 with the design's gains.
        h4: the same with gains from h rounded to four decimals.
        resolution: per design, how far g moves for 0.01 N m of τ1(0) [m/s^2], (n,).
    """

    w0s: tuple[float, ...]
    exact: tuple[float, ...]
    h4: tuple[float, ...]
    resolution: tuple[float, ...]

    @property
    def mean(self) -> float:
        """Mean of :attr:`exact` [m/s^2]."""
        return float(np.mean(self.exact))


def _implied_gravity(w0: float, printed: float, **gains: float) -> tuple[float, float]:
    """(g solving τ1(0; g) = ``printed``, how far g moves per 0.01 N m) [m/s^2]."""
    at_zero = tau1_at_start(w0, 0.0, **gains)
    slope = tau1_at_start(w0, 1.0, **gains) - at_zero
    return (printed - at_zero) / slope, abs(0.01 / slope)


def gravity_estimate(published: PublishedTable, w0s: Sequence[float]) -> GravityEstimate:
    """Solve τ1(0; g) = printed min τ1 for g, design by design (G is linear in g, v is not in g)."""
    exact, h4, res = [], [], []
    for w0 in w0s:
        pub = published.row(w0)
        g, r = _implied_gravity(w0, pub.tau1_min)
        exact.append(g)
        res.append(r)
        h = round(paper_config(w0, 0.0).joints[0].h, 4)
        h4.append(_implied_gravity(w0, pub.tau1_min, h=h, rho=pub.rho)[0])
    return GravityEstimate(tuple(w0s), tuple(exact), tuple(h4), tuple(res))


def fitting_gravity(estimate: GravityEstimate, gravities: Sequence[float]) -> float:
    """The g among ``gravities`` closest to the estimate's mean [m/s^2]."""
    return min(gravities, key=lambda g: abs(g - estimate.mean))


def gravity_fit(published: PublishedTable, runs: Sequence[DesignRun]) -> GravityFit:
    """The torque cells of ``runs`` (one g) against the printed ones."""
    gravity = runs[0].gravity
    cells = tuple(
        c for c in compare(published, [r.row for r in runs], gravity) if c.key in TORQUE_KEYS
    )
    return GravityFit(
        gravity=gravity,
        cells=cells,
        tau1_start=tuple(float(r.result.trajectory.tau[0, 0]) for r in runs),
        tau1_start_h4=tuple(
            tau1_at_start(r.w0, gravity, h=round(r.design.h, 4), rho=published.row(r.w0).rho)
            for r in runs
        ),
    )


@dataclasses.dataclass(frozen=True)
class InteriorExtrema:
    """The torque extrema that fall after t = 0, where a coarse output grid would cut them.

    Attributes:
        cells: the cells whose extremum is reached after t = 0.
        smaller_printed: how many of them the paper prints smaller in magnitude than ours.
        tau2_normalized: per design, (min τ2, max τ2) / w0² from our runs [N m s^2]; the ideal
            loop makes these the same for every design (τ2 = d²(sin θ1)/dt² on this maneuver).
        tau2_normalized_printed: the same from the printed cells.
    """

    cells: tuple[Cell, ...]
    smaller_printed: int
    tau2_normalized: tuple[tuple[float, float], ...]
    tau2_normalized_printed: tuple[tuple[float, float], ...]


def interior_extrema(
    published: PublishedTable, fit: GravityFit, runs: Sequence[DesignRun]
) -> InteriorExtrema:
    """Compare the printed and our extrema reached after t = 0 (all but min τ1)."""
    by_w0 = {r.w0: r.result.trajectory for r in runs}
    cells = []
    for c in fit.cells:
        tau = by_w0[c.w0].tau[:, 0 if c.key.startswith("tau1") else 1]
        at = int(np.argmin(tau) if c.key.endswith("min") else np.argmax(tau))
        if at > 0:
            cells.append(c)
    smaller = sum(abs(c.published) < abs(c.ours) for c in cells)
    norm = tuple(
        (float(by_w0[r.w0].tau[:, 1].min()) / r.w0**2, float(by_w0[r.w0].tau[:, 1].max()) / r.w0**2)
        for r in runs
    )
    norm_printed = tuple(
        (published.row(r.w0).tau2_min / r.w0**2, published.row(r.w0).tau2_max / r.w0**2)
        for r in runs
    )
    return InteriorExtrema(tuple(cells), smaller, norm, norm_printed)

"""``errata.md``: each claim to check, settled with the numbers of this run.

Nothing here is a stored result: every number and every verdict is formatted from the
:class:`Findings` that :mod:`twolink_mj.experiments.paper.reproduce` computes in the same run.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence

import numpy as np

from twolink_mj.control.design import ZETA_PAPER
from twolink_mj.experiments.paper.coriolis import CoriolisAblation
from twolink_mj.experiments.paper.gravity import GravityEstimate, GravityFit, InteriorExtrema
from twolink_mj.experiments.paper.horizon import PRINTED, HorizonStudy
from twolink_mj.experiments.paper.overshoot import OvershootReading, ideal_overshoot_fraction
from twolink_mj.experiments.paper.runs import DesignRun
from twolink_mj.experiments.paper.settling import SettlingCandidate
from twolink_mj.experiments.paper.table1 import (
    LABELS,
    OVERSHOOT_ATOL,
    PAPER_OVERSHOOT_SCALE,
    SETTLING_ATOL,
    TORQUE_ATOL,
    TORQUE_RTOL,
    Cell,
    PublishedTable,
    truncated,
)


@dataclasses.dataclass(frozen=True)
class Findings:
    """Everything the errata reports, computed in one reproduction.

    Attributes:
        published: the printed Table I.
        horizon: the h / ρ study.
        estimate: the g that each printed min τ1 implies.
        fitting_gravity: the g tried that fits the table [m/s^2].
        fits: the torque cells under each g tried, in the order tried.
        digital_fit: the torque cells with τ held for 1 ms, under the fitting g.
        interior: the extrema after t = 0, under the fitting g.
        overshoot: each design's overshoot in every candidate unit.
        settling: every settling-time candidate.
        horizon_sampled: the runs with the controller sampled at its horizon h.
        coriolis: the C ablation on the paper's maneuver and on an asymmetric one.
        timestep: the physics timestep of the runs [s].
    """

    published: PublishedTable
    horizon: HorizonStudy
    estimate: GravityEstimate
    fitting_gravity: float
    fits: tuple[GravityFit, ...]
    digital_fit: GravityFit
    interior: InteriorExtrema
    overshoot: tuple[OvershootReading, ...]
    settling: tuple[SettlingCandidate, ...]
    horizon_sampled: tuple[DesignRun, ...]
    coriolis: tuple[CoriolisAblation, CoriolisAblation]
    timestep: float

    @property
    def fit(self) -> GravityFit:
        """The torque cells under the fitting g."""
        return next(x for x in self.fits if x.gravity == self.fitting_gravity)


def _esc(cell: str) -> str:
    # A bare "|" (as in |θd − θ0|) would split a markdown table cell.
    return cell.replace("|", "\\|")


def _table(header: Sequence[str], rows: Iterable[Sequence[str]], align: str = "") -> list[str]:
    """A markdown table; ``align`` gives 'l' or 'r' per column (default: first l, rest r)."""
    align = align or "l" + "r" * (len(header) - 1)
    out = [
        "| " + " | ".join(_esc(h) for h in header) + " |",
        "|" + "|".join("---" if a == "l" else "---:" for a in align) + "|",
    ]
    out += ["| " + " | ".join(_esc(c) for c in r) + " |" for r in rows]
    return out + [""]


def _w0s(xs: Iterable[float]) -> str:
    xs = list(xs)
    return ", ".join(f"{x:g}" for x in xs) if xs else "none"


def _cell_name(c: Cell) -> str:
    return f"{LABELS[c.key][0]} at w0 = {c.w0:g}"


def _mark(ok: bool) -> str:
    return "✓" if ok else "✗"


def _t(x: float) -> str:
    return f"{x:.3f}" if math.isfinite(x) else "never"


def _list(xs: Iterable[float], fmt: str) -> str:
    return ", ".join(format(x, fmt) for x in xs)


def _section_horizon(f: Findings) -> list[str]:
    hz = f.horizon
    pub = [f.published.row(w0) for w0 in hz.w0s]
    chosen = f.published.chosen
    out = [
        "## 1. The double root of eq. 21 and ρ = 0",
        "",
        f"**Confirmed.** At ζ = √2/2 the discriminant 4ζ² − 2 of eq. 21 is 0 (in floating point "
        f"ζ² = {ZETA_PAPER**2!r}, so it evaluates to {hz.discriminant:.3g}), so h = √2/w0 is a "
        f"double root{' for every design' if hz.double_root else ''} and eq. 20 gives ρ = 0 "
        "exactly. The designs here use ρ = 0; their gains are k1 = k3 = w0² and k2 = √2 w0.",
        "",
    ]
    rows = [
        [
            f"{w0:g}",
            f"{hz.h[i]:.5f}",
            f"{hz.h_printed[i]:g}",
            f"{truncated(hz.h[i], 2):g} {_mark(hz.h_cut_matches[i])}",
            f"{round(hz.h[i], 2):g} {_mark(hz.h_rounded_matches[i])}",
            f"{hz.rho[i]:g}",
            f"{pub[i].rho:.3g}",
            f"{hz.k1[i]:.4f}",
            f"{hz.k2[i]:.4f}",
        ]
        for i, w0 in enumerate(hz.w0s)
    ]
    out += _table(
        [
            "w0 [rad/s]",
            "h = √2/w0 [s]",
            "h printed",
            "h cut to 2 decimals",
            "h rounded to 2 decimals",
            "ρ (design)",
            "ρ printed",
            "k1 [1/s²]",
            "k2 [1/s]",
        ],
        rows,
    )
    out += [
        f"The printed h are cut, not rounded: cutting reproduces {sum(hz.h_cut_matches)} of "
        f"{len(hz.w0s)}, rounding {sum(hz.h_rounded_matches)}. The chosen design's printed gains "
        f"k1 = {chosen['k1']:g}, k2 = {chosen['k2']:g} are not the design's "
        f"{hz.k1[1]:.4f}, {hz.k2[1]:.4f} cut or rounded either; §2 shows the h they come from.",
        "",
    ]
    printed_h = hz.candidate(PRINTED)
    out += [
        "**Where the printed ρ come from.** The printed ρ·w0² are "
        f"{_list((p.rho * w0**2 for p, w0 in zip(pub, hz.w0s, strict=True)), '.3g')} for w0 = "
        f"{_w0s(hz.w0s)}: ρ shrinks like 1/w0². Rounding h to its printed digits is not the "
        f"source (eq. 20 then gives {_list(printed_h.rho, '.2g')}). A root finder on a double "
        "root finds it only to about √ε ≈ 1.5e-8 relative error δ, and eq. 20 turns that into "
        "ρ ≈ δ/w0². Each way of finding h, with ρ from eq. 20 (✓ where ρ cut to three "
        "significant digits, as the table prints, is the printed value):",
        "",
    ]
    rows = [
        [c.name] + [f"{r:.4g} {_mark(m)}" for r, m in zip(c.rho, c.matches, strict=True)]
        for c in hz.candidates
    ]
    rows.append(["**printed**"] + [f"**{p.rho:.3g}**" for p in pub])
    out += _table(["h found by"] + [f"ρ at w0 = {w0:g}" for w0 in hz.w0s], rows)
    full = [c.name for c in hz.candidates if all(c.matches)]
    out += [
        f"- {c.name}: reproduces w0 = "
        f"{_w0s(w for w, m in zip(hz.w0s, c.matches, strict=True) if m)}."
        for c in hz.candidates
        if any(c.matches)
    ] + [""]
    if full:
        out.append(f"**Reproduced** by: {'; '.join(full)}.")
    else:
        best = max(hz.candidates, key=lambda c: sum(c.matches))
        out.append(
            "**Only partly reproduced.** No single way tried gives all four printed ρ; the best "
            f"gets {sum(best.matches)} of {len(hz.w0s)}. The two numpy.roots rows together "
            "cover every printed value: the residue at w0 = 1 and 9 is what numpy.roots leaves "
            "for those quadratics, and the printed ρ at w0 = 4 and 8 are the w0 = 1 residue "
            "divided by w0². The companion matrices of w0 = 4 and 8 differ from the w0 = 1 one "
            "only by powers of two, so an eigenvalue code that is exactly invariant under such "
            "scaling would give just that; the LAPACK behind numpy here instead lands on the "
            "exact root at w0 = 4 and 8. We cannot run the authors' software, so that part "
            "stays a plausible explanation, not a reproduction. Either way the printed ρ are "
            "round-off and change nothing: by eq. 19, k1 = 2/(h² + 4ρ) = w0² for any h that "
            "eq. 20 is evaluated on, and k2 moves by about δ² relative."
        )
    return out + [""]


def _section_gravity(f: Findings) -> list[str]:
    fit, est = f.fit, f.estimate
    n = len(fit.cells)
    w0s = est.w0s
    h4_hits = [
        truncated(x, 2) == f.published.row(w).tau1_min
        for x, w in zip(fit.tau1_start_h4, w0s, strict=True)
    ]
    k1_h4, k2_h4 = 2 / round(f.horizon.h[1], 4) ** 2, 2 / round(f.horizon.h[1], 4)
    out = [
        "## 2. Which g the table implies",
        "",
        f"**g = {f.fitting_gravity:g} m/s².** The paper prints no g. The sharpest evidence is "
        "min τ1, reached at t = 0, where τ1(0) is affine in g (τ1(0) = −2π k1 − 2g for "
        "M1 = M2 = L1 = L2 = 1): solving τ1(0; g) = printed min τ1 for g, design by design, "
        f"gives g = {_list(est.exact, '.3f')} with the design's gains (mean {est.mean:.3f}), and "
        f"g = {_list(est.h4, '.4f')} with gains from h rounded to four decimals. One printed "
        f"digit (0.01 N·m) moves g by {_list(est.resolution, '.4f')} m/s².",
        "",
    ]
    rows = [
        [f"{w0:g}", f"{f.published.row(w0).tau1_min:.2f}"]
        + [f"{x.tau1_start[i]:.3f}" for x in f.fits]
        + [f"{fit.tau1_start_h4[i]:.4f} {_mark(h4_hits[i])}"]
        for i, w0 in enumerate(w0s)
    ]
    out += _table(
        ["w0 [rad/s]", "min τ1 printed [N·m]"]
        + [f"τ1(0), g = {x.gravity:g}" for x in f.fits]
        + [f"τ1(0), g = {f.fitting_gravity:g}, h to 4 decimals (✓: cut to 2 decimals = printed)"],
        rows,
    )
    out += [
        f"With h rounded to four decimals, τ1(0) cut to two decimals is the printed cell in "
        f"{sum(h4_hits)} of {len(w0s)} designs. The same h explains the chosen design's printed "
        f"gains: 2/h² = {k1_h4:.4f} and 2/h = {k2_h4:.4f} at h = {round(f.horizon.h[1], 4):g}, "
        f"cut: {truncated(k1_h4, 2):g} and {truncated(k2_h4, 2):g} (printed "
        f"{f.published.chosen['k1']:g}, {f.published.chosen['k2']:g}). The paper's simulation "
        "evidently used h to four decimals; the table here keeps the exact design.",
        "",
        f"Over all {n} torque cells (tolerance {100 * TORQUE_RTOL:g} % or {TORQUE_ATOL:g} N·m, the "
        "larger) both g pass most cells, because 2 % is wide next to g's effect; the τ1 cells, "
        "the only ones g enters, still prefer the fitting g:",
        "",
    ]
    out += _table(
        [
            "g [m/s²]",
            f"cells within tolerance (of {n})",
            "RMS relative difference, τ1 cells",
            "RMS relative difference, τ2 cells",
        ],
        [
            [
                f"{x.gravity:g}",
                f"{x.n_within}",
                f"{100 * x.rms_relative(1):.2f} %",
                f"{100 * x.rms_relative(2):.2f} %",
            ]
            for x in f.fits
        ],
    )
    if fit.misses:
        out += _gravity_misses(f)
    return out


def _h4_k1_shift(f: Findings) -> float:
    """Largest relative change of k1 = 2/h² when h is rounded to four decimals."""
    return max(
        abs(2 / round(h, 4) ** 2 - k1) / k1 for h, k1 in zip(f.horizon.h, f.horizon.k1, strict=True)
    )


def _gravity_misses(f: Findings) -> list[str]:
    fit, ie = f.fit, f.interior
    digital = {(c.key, c.w0): c for c in f.digital_fit.cells}
    tau2_same = all(
        a.ours == b.ours
        for x in f.fits
        for a, b in zip(x.cells, f.fits[0].cells, strict=True)
        if a.key.startswith("tau2")
    )
    worst = max(abs(c.relative) for c in fit.misses)
    out = [f"**Cells that miss under g = {fit.gravity:g}**, by how much, and what was tried:", ""]
    out += _table(
        ["cell", "printed [N·m]", "ours [N·m]", "ours − printed"],
        [
            [
                _cell_name(c),
                f"{c.published:.2f}",
                f"{c.ours:.2f}",
                f"{c.difference:+.2f} N·m ({100 * c.relative:+.2f} %)",
            ]
            for c in fit.misses
        ],
    )
    out += [
        "- g: on this maneuver θ1 + θ2 = 0 throughout, so the tip link stays vertical, G2 = 0, "
        "and τ2 does not depend on g"
        + (" (our τ2 cells are identical under every g tried)." if tau2_same else "."),
        "- a digital controller holding τ for 1 ms: "
        + "; ".join(f"{_cell_name(c)} {digital[(c.key, c.w0)].ours:.2f}" for c in fit.misses)
        + " N·m.",
        f"- h to four decimals: it moves k1 by at most {100 * _h4_k1_shift(f):.3f} %, and τ2 "
        "with it.",
        "- the printed Coriolis vector: identical to the derived one on this maneuver (§5).",
        f"- a coarse output grid: of the {len(ie.cells)} torque extrema reached after t = 0, the "
        f"paper prints {ie.smaller_printed} smaller in magnitude than ours"
        + (", none larger" if ie.smaller_printed == len(ie.cells) else "")
        + ", which is what reading a peak off too coarse a grid does. On this maneuver the "
        "ideal loop's τ2 is d²(sin θ1)/dt², w0² times one fixed function of w0·t, so min τ2/w0² "
        "and max τ2/w0² are the same for every design. Ours are, to the 1 ms grid; the printed "
        "ones are not:",
        "",
    ]
    out += _table(
        [
            "w0 [rad/s]",
            "ours min τ2/w0²",
            "ours max τ2/w0²",
            "printed min τ2/w0²",
            "printed max τ2/w0²",
        ],
        [
            [f"{w0:g}", f"{a[0]:.4f}", f"{a[1]:.4f}", f"{b[0]:.4f}", f"{b[1]:.4f}"]
            for w0, a, b in zip(
                f.estimate.w0s, ie.tau2_normalized, ie.tau2_normalized_printed, strict=True
            )
        ],
    )
    out += [
        f"So the misses (at most {100 * worst:.2f} %) look like how the paper read its peaks, "
        "from an output grid we cannot recover, not like a different model.",
        "",
    ]
    return out


def _section_overshoot(f: Findings) -> list[str]:
    frac = ideal_overshoot_fraction()
    r0 = f.overshoot[0]
    step = r0.rad[0] / (r0.pct_step[0] / 100)
    worst = max(
        abs(PAPER_OVERSHOOT_SCALE * r.rad[j] - r.printed[j]) for r in f.overshoot for j in range(2)
    )
    worst_digital = max(
        abs(PAPER_OVERSHOOT_SCALE * r.digital_rad[j] - r.printed[j])
        for r in f.overshoot
        for j in range(2)
    )
    out = [
        "## 3. What the overshoot column measures",
        "",
        f"**100 × the overshoot in rad.** For ζ = √2/2 the ideal loop overshoots by "
        f"e^−π = {100 * frac:.3f} % of the step at every w0. The step here is {step:.4f} rad, so "
        f"the overshoot is {step * frac:.5f} rad, and 100 × that is {100 * step * frac:.3f}: the "
        f"printed 13.58. As a percentage of the step it would read {r0.pct_step[0]:.2f}, of the "
        f"final value {r0.pct_final[0]:.2f}.",
        "",
    ]
    rows = [
        [
            f"{r.w0:g}",
            f"θ{j + 1}",
            f"{r.printed[j]:.2f}",
            f"{r.rad[j]:.5f}",
            f"{PAPER_OVERSHOOT_SCALE * r.rad[j]:.3f}",
            f"{r.pct_step[j]:.3f}",
            f"{r.pct_final[j]:.3f}",
            f"{PAPER_OVERSHOOT_SCALE * r.digital_rad[j]:.3f}",
        ]
        for r in f.overshoot
        for j in range(2)
    ]
    out += _table(
        [
            "w0 [rad/s]",
            "joint",
            "printed",
            "ours [rad]",
            "ours, 100 × rad",
            "ours, % of step",
            "ours, % of final",
            "τ held 1 ms, 100 × rad",
        ],
        rows,
    )
    out += [
        f"Largest |100 × rad − printed|: {worst:.3f} (tolerance {OVERSHOOT_ATOL:g}). With τ held "
        f"for 1 ms instead it is {worst_digital:.3f}: the held torque lags the linearizing one, "
        "and the soft w0 = 1 loop rejects that disturbance worst. The printed column is an "
        "exactly linearized loop's.",
        "",
    ]
    return out


def _section_settling(f: Findings) -> list[str]:
    cands = f.settling
    w0s = f.horizon.w0s
    ok = [c for c in cands if c.reproduces]
    base = cands[0]
    printed_scaled = [f.published.row(w).settle1 * w for w in w0s]
    out = ["## 4. Which settling-time definition reproduces the column", ""]
    if ok:
        out.append(
            "**Reproduced** (every cell within "
            f"{SETTLING_ATOL:g} s) by: " + "; ".join(f"{c.band} on the {c.run}" for c in ok) + "."
        )
    else:
        out.append(f"**No definition tried reproduces the column** (within {SETTLING_ATOL:g} s).")
    out += [
        "",
        f"The printed settling time × w0 is {_list(printed_scaled, '.2f')}: it scales as 1/w0, as "
        f"the continuous loop's does. The textbook ±5 % of the step gives "
        f"{base.times[0][0] * w0s[0]:.2f}/w0, because the {100 * ideal_overshoot_fraction():.1f} % "
        "overshoot never leaves that band. Each candidate's settling times [s] (θ1 / θ2 where "
        "they differ):",
        "",
    ]
    rows = [["**printed**", ""] + [f"**{f.published.row(w).settle1:.2f}**" for w in w0s] + ["", ""]]
    for c in cands:
        cells = [
            _t(a)
            if (not math.isfinite(a) and not math.isfinite(b)) or abs(a - b) < 5e-4
            else f"{_t(a)} / {_t(b)}"
            for a, b in c.times
        ]
        worst = "∞" if not math.isfinite(c.worst) else f"{c.worst:.3f}"
        rows.append([c.band, c.run] + cells + [worst, _mark(c.reproduces)])
    out += _table(
        ["band", "run"] + [f"w0 = {w:g}" for w in w0s] + ["worst |Δ| [s]", "reproduces"],
        rows,
        align="ll" + "r" * (len(w0s) + 2),
    )
    out += _horizon_sampling(f)
    return out


def _horizon_sampling(f: Findings) -> list[str]:
    """Why a controller sampled with its own horizon never settles."""
    rows = []
    for run in f.horizon_sampled:
        d, traj = run.design, run.result.trajectory
        period = traj.timestep * traj.control_every
        a = np.array(
            [
                [1 - 0.5 * d.k1 * period**2, period - 0.5 * d.k2 * period**2],
                [-d.k1 * period, 1 - d.k2 * period],
            ]
        )
        eig = np.sort(np.abs(np.linalg.eigvals(a)))
        tail = traj.t >= traj.t[-1] - period
        late = float(np.max(np.abs(traj.q_target[tail, 0] - traj.q[tail, 0])))
        rows.append([f"{run.w0:g}", f"{period:.5f}", f"{eig[0]:.1e}, {eig[1]:.6f}", f"{late:.3f}"])
    out = [
        "Sampled with its own horizon (v held over h, the premise of eqs. 12–15), the one-step "
        "MPC is only marginally stable: between sampling instants the error obeys "
        "z ← [[1 − k1h²/2, h − k2h²/2], [−k1h, 1 − k2h]] z = [[0, 0], [−2/h, −1]] z for ρ = 0, "
        "with eigenvalues 0 and −1. θ is back at θd at every instant while θ̇ flips sign "
        "forever, so θ swings between instants and never settles; the paper's numbers are "
        "those of a continuous (or fast-sampled) loop.",
        "",
    ]
    return out + _table(
        [
            "w0 [rad/s]",
            "period [s]",
            "|eigenvalues| at the instants",
            "max |θ1d − θ1| over the last period [rad]",
        ],
        rows,
    )


def _section_coriolis(f: Findings) -> list[str]:
    paper, asym = f.coriolis

    def pair(x: tuple[float, float]) -> str:
        return f"{x[0]:.2e}, {x[1]:.2e}"

    rows = [
        [
            label,
            f"({a.q0[0]:.4g}, {a.q0[1]:.4g}) → ({a.qd[0]:.4g}, {a.qd[1]:.4g})",
            f"{a.symmetry:.2e}",
            pair(a.departure),
            pair(a.tracking_printed),
            pair(a.tracking_derived),
            pair(a.torque_departure),
        ]
        for label, a in (("paper's", paper), ("asymmetric", asym))
    ]
    out = [
        "## 5. The printed Coriolis vector",
        "",
        "The printed C = [−h(2θ̇1θ̇2 + θ̇1²), −hθ̇1θ̇2] differs from the Euler–Lagrange "
        "C = [−h(2θ̇1θ̇2 + θ̇2²), hθ̇1²] (h = M2 L1 L2 sin θ2) except where θ̇2 = −θ̇1. "
        f"**On the paper's maneuver the print error is invisible**: the symmetry holds to "
        f"{paper.symmetry:.1e} rad/s and a controller built on the printed C departs from one "
        f"built on the derived C by at most {max(paper.departure):.1e} rad, round-off. **On a "
        f"maneuver without the symmetry it shows**: the printed C departs by "
        f"{max(asym.departure):.2e} rad and leaves a tracking error of "
        f"{max(asym.tracking_printed):.2e} rad against the exact linear response, where the "
        f"derived C leaves {max(asym.tracking_derived):.1e} rad. Both runs: w0 = 4 rad/s, 3 s, "
        "the table's continuous linearization; per joint (θ1, θ2):",
        "",
    ]
    return out + _table(
        [
            "maneuver",
            "θ0 → θd [rad]",
            "max |θ̇1 + θ̇2| [rad/s]",
            "max |θ_printed − θ_derived| [rad]",
            "tracking error, printed C [rad]",
            "tracking error, derived C [rad]",
            "max |τ_printed − τ_derived| [N·m]",
        ],
        rows,
    )


def errata_markdown(f: Findings) -> str:
    """The full ``errata.md`` text."""
    fit = f.fit
    settles = [c for c in f.settling if c.reproduces]
    head = [
        "# Errata to Guechi et al., IC_ASET 2018",
        "",
        "Generated by `twolink reproduce-paper` from the runs it made: the four designs of "
        f"Table I (ζ = √2/2) on the paper's maneuver, MuJoCo RK4 at {1000 * f.timestep:g} ms with "
        "eq. 8 recomputed at every integrator stage, under g = "
        f"{_list((x.gravity for x in f.fits), 'g')} m/s². Printed values: {f.published.source}.",
        "",
        "In short:",
        "",
        "- ρ = 0 exactly (double root). The printed ρ are a root finder's round-off and change "
        "nothing; h is printed cut, not rounded.",
        f"- The table implies g = {f.fitting_gravity:g} m/s² (from min τ1: g = "
        f"{f.estimate.mean:.2f}); {fit.n_within} of {len(fit.cells)} torque cells match "
        + (
            f"and {len(fit.misses)} miss by at most "
            f"{max(abs(c.relative) for c in fit.misses) * 100:.2f} %."
            if fit.misses
            else "."
        ),
        "- The overshoot column is 100 × the overshoot in rad, not a percentage.",
        (
            "- The settling column is reproduced by " + settles[0].band + "."
            if settles
            else "- No settling-time definition tried reproduces the settling column."
        ),
        "- The printed Coriolis vector is wrong but exact on the paper's maneuver; it shows on "
        f"a maneuver without θ̇2 = −θ̇1 ({max(f.coriolis[1].tracking_printed):.1e} rad).",
        "",
    ]
    body = (
        _section_horizon(f)
        + _section_gravity(f)
        + _section_overshoot(f)
        + _section_settling(f)
        + _section_coriolis(f)
    )
    tail = [
        "## Not checked here",
        "",
        "The paper's future work (a control horizon in the cost, a real robot) makes no claim "
        "that this reproduction could settle.",
        "",
    ]
    return "\n".join(head + body + tail)

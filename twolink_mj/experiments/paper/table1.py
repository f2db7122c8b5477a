"""Table I of the paper, as printed and as this testbed computes it, side by side.

The printed table is package data (``table1_published.json``, transcribed from Guechi,
Bouzoualegh, Messikh, Blažič, "Model predictive control of a two-link robot arm", IC_ASET 2018,
pp. 409-414, Table I), so that the comparison needs nothing outside the package.

Two columns need a reading before they can be compared; both readings are settled with
evidence in ``errata.md`` (see :mod:`twolink_mj.experiments.paper.errata`):

* "tr ±5 % [s]" is reproduced by a band of ±0.05 rad around θd, not ±5 % of any size;
* "D [%]" is 100 x the overshoot in rad, not a percentage of the step.

The textbook quantities (±5 % of the step, overshoot in % of the step) are listed beside them.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from collections.abc import Mapping, Sequence
from importlib import resources

from twolink_mj.control.design import JointDesign
from twolink_mj.sim.metrics import overshoot, run_metrics, settling_time
from twolink_mj.sim.trajectory import Trajectory

PUBLISHED_RESOURCE = "table1_published.json"

# The paper's "±5 %" band, read as an absolute half-width: 0.05 rad around θd [rad].
PAPER_SETTLING_HALFWIDTH = 0.05
# The paper's "overshoot in %": 100 x the overshoot in rad.
PAPER_OVERSHOOT_SCALE = 100.0

# Relative and absolute torque tolerance: a cell matches within 2 % or 0.1 N m, the larger.
TORQUE_RTOL = 0.02
TORQUE_ATOL = 0.1
# Settling times are printed to 0.01 s, and it is not clear whether rounded or truncated.
SETTLING_ATOL = 0.01
# The overshoot column is printed to 0.01; the ideal loop gives 13.576 at every w0.
OVERSHOOT_ATOL = 0.05


@dataclasses.dataclass(frozen=True)
class Table1Row:
    """One column of Table I (one design), in the paper's units and its field order.

    Attributes:
        w0: designed natural frequency [rad/s].
        h: prediction horizon [s].
        rho: velocity-error weight [s^2].
        tau1_min: smallest τ1 [N m].
        tau1_max: largest τ1 [N m].
        tau2_min: smallest τ2 [N m].
        tau2_max: largest τ2 [N m].
        settle1: settling time of θ1 [s].
        settle2: settling time of θ2 [s].
        overshoot1: overshoot of θ1 in the paper's unit (100 x rad).
        overshoot2: overshoot of θ2 in the paper's unit (100 x rad).
    """

    w0: float
    h: float
    rho: float
    tau1_min: float
    tau1_max: float
    tau2_min: float
    tau2_max: float
    settle1: float
    settle2: float
    overshoot1: float
    overshoot2: float

    def value(self, key: str) -> float:
        """The value of the field named ``key``."""
        return float(getattr(self, key))


FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(Table1Row))
TORQUE_KEYS: tuple[str, ...] = ("tau1_min", "tau1_max", "tau2_min", "tau2_max")

# What each row of the table shows: label, unit, and how many decimals to print ours with.
LABELS: dict[str, tuple[str, str, str]] = {
    "h": ("h", "s", ".4f"),
    "rho": ("ρ", "s²", ".3g"),
    "tau1_min": ("min τ1", "N·m", ".2f"),
    "tau1_max": ("max τ1", "N·m", ".2f"),
    "tau2_min": ("min τ2", "N·m", ".2f"),
    "tau2_max": ("max τ2", "N·m", ".2f"),
    "settle1": ("settling θ1, ±0.05 rad", "s", ".3f"),
    "settle2": ("settling θ2, ±0.05 rad", "s", ".3f"),
    "overshoot1": ("overshoot θ1", "100 × rad", ".3f"),
    "overshoot2": ("overshoot θ2", "100 × rad", ".3f"),
}


# The paper's own row names where ours differ (its units as printed).
PRINTED_LABELS: dict[str, tuple[str, str]] = {
    "settle1": ("tr θ1 ±5 %", "s"),
    "settle2": ("tr θ2 ±5 %", "s"),
    "overshoot1": ("D θ1", "%"),
    "overshoot2": ("D θ2", "%"),
}


@dataclasses.dataclass(frozen=True)
class PublishedTable:
    """Table I as printed.

    Attributes:
        source: where the numbers come from.
        rows: one row per design, in the paper's order (w0 = 1, 4, 8, 9 rad/s).
        chosen: the chosen design of Sec. IV as printed: w0, h, ρ, k1, k2, k3.
    """

    source: str
    rows: tuple[Table1Row, ...]
    chosen: dict[str, float]

    @property
    def w0s(self) -> tuple[float, ...]:
        """The designs' natural frequencies [rad/s]."""
        return tuple(r.w0 for r in self.rows)

    def row(self, w0: float) -> Table1Row:
        """The printed row of the design with natural frequency ``w0`` [rad/s]."""
        for r in self.rows:
            if r.w0 == w0:
                return r
        raise KeyError(f"Table I has no design with w0 = {w0:g}; it has {self.w0s}")


def load_published() -> PublishedTable:
    """The printed Table I, from the package data."""
    text = resources.files(__package__).joinpath(PUBLISHED_RESOURCE).read_text(encoding="utf-8")
    raw = json.loads(text)
    if len(raw["columns"]) != len(FIELDS):
        raise ValueError(f"{PUBLISHED_RESOURCE}: expected {len(FIELDS)} columns")
    rows = tuple(Table1Row(*(float(x) for x in r)) for r in raw["rows"])
    chosen = {k: float(v) for k, v in raw["chosen_design"].items()}
    return PublishedTable(source=str(raw["citation"]), rows=rows, chosen=chosen)


def truncated(x: float, decimals: int) -> float:
    """``x`` cut (not rounded) to ``decimals`` decimals, as the paper prints h and the gains."""
    scale = 10.0**decimals
    # The small nudge keeps 0.35 * 100 = 34.999... from truncating to 0.34.
    return math.trunc(x * scale + math.copysign(1e-9, x)) / scale


def truncated_significant(x: float, digits: int) -> float:
    """``x`` cut (not rounded) to ``digits`` significant digits (1.8250e-8 -> 1.82e-8 for 3)."""
    if x == 0.0 or not math.isfinite(x):
        return x
    return truncated(x, digits - 1 - math.floor(math.log10(abs(x))))


def row_from_run(design: JointDesign, traj: Trajectory) -> Table1Row:
    """Our Table I column for one design, read the way the paper's columns are (see above).

    Args:
        design: the joints' design (both joints alike, as in the paper).
        traj: the run of that design on the paper's maneuver.
    """
    t = traj.t
    settle, over = [], []
    for j in range(2):
        y = traj.q[:, j]
        target = float(traj.q_target[0, j])
        settle.append(settling_time(t, y, target, PAPER_SETTLING_HALFWIDTH))
        over.append(PAPER_OVERSHOOT_SCALE * overshoot(y, float(y[0]), target))
    tau = traj.tau
    w0 = design.w0 if design.w0 is not None else design.natural_frequency
    return Table1Row(
        w0=float(w0),
        h=design.h,
        rho=design.rho,
        tau1_min=float(tau[:, 0].min()),
        tau1_max=float(tau[:, 0].max()),
        tau2_min=float(tau[:, 1].min()),
        tau2_max=float(tau[:, 1].max()),
        settle1=settle[0],
        settle2=settle[1],
        overshoot1=over[0],
        overshoot2=over[1],
    )


def torque_tolerance(published: float) -> float:
    """The torque tolerance for a printed value: 2 % of it or 0.1 N m, the larger [N m]."""
    return max(TORQUE_RTOL * abs(published), TORQUE_ATOL)


def within(key: str, ours: float, published: float) -> bool | None:
    """Whether our value reproduces the printed one; None where no match is expected (ρ).

    h is compared to its printed digits (cut to 2 decimals), torques within
    :func:`torque_tolerance`, settling times within 0.01 s, overshoots within 0.05.
    """
    if key == "rho":
        return None
    if key == "h":
        return truncated(ours, 2) == published
    if key in TORQUE_KEYS:
        return abs(ours - published) <= torque_tolerance(published)
    if key.startswith("settle"):
        return math.isfinite(ours) and abs(ours - published) <= SETTLING_ATOL
    return abs(ours - published) <= OVERSHOOT_ATOL


@dataclasses.dataclass(frozen=True)
class Cell:
    """One cell of Table I, ours beside the printed one.

    Attributes:
        key: the :class:`Table1Row` field.
        w0: the design [rad/s].
        gravity: g of our run [m/s^2].
        published: the printed value.
        ours: our value.
        within: True if it reproduces the printed value (:func:`within`), None for ρ.
    """

    key: str
    w0: float
    gravity: float
    published: float
    ours: float
    within: bool | None

    @property
    def difference(self) -> float:
        """Ours - published."""
        return self.ours - self.published

    @property
    def relative(self) -> float:
        """(ours - published) / |published|, NaN where the printed value is 0."""
        return self.difference / abs(self.published) if self.published else math.nan


def compare(
    published: PublishedTable, ours: Sequence[Table1Row], gravity: float
) -> tuple[Cell, ...]:
    """Every cell of our rows (one g) beside the printed ones, w0 by w0 and field by field."""
    cells = []
    for row in ours:
        pub = published.row(row.w0)
        for key in FIELDS[1:]:
            a, b = row.value(key), pub.value(key)
            cells.append(Cell(key, row.w0, gravity, b, a, within(key, a, b)))
    return tuple(cells)


Textbook = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]


def textbook_metrics(traj: Trajectory) -> Textbook:
    """The textbook step-response quantities of a run, per joint (θ1, θ2).

    Returns:
        (settling time with ±5 % of the step [s], overshoot [% of the step], steady-state
        offset [rad], which the band is wide enough to hide).
    """
    m = run_metrics(traj, band=0.05, reference="step").joints
    return (
        (m[0].settling_time, m[1].settling_time),
        (m[0].overshoot_pct, m[1].overshoot_pct),
        (m[0].offset, m[1].offset),
    )


def _fmt(key: str, x: float) -> str:
    if not math.isfinite(x):
        return "never"
    return format(x, LABELS[key][2])


def _published_fmt(key: str, x: float) -> str:
    return f"{x:.3g}" if key == "rho" else f"{x:g}" if key == "h" else f"{x:.2f}"


def _diff_fmt(cell: Cell) -> str:
    if not math.isfinite(cell.ours):
        return "—"
    mark = {True: " ✓", False: " ✗", None: ""}[cell.within]
    if cell.key == "rho":
        return f"{cell.difference:+.3g}"
    if cell.key in TORQUE_KEYS:
        return f"{cell.difference:+.2f} ({100 * cell.relative:+.2f} %){mark}"
    if cell.key == "h":
        return f"cut to {truncated(cell.ours, 2):g}{mark}"
    return f"{cell.difference:+.3f}{mark}"


def _joint_pair(a: float, b: float, fmt: str) -> str:
    if not (math.isfinite(a) and math.isfinite(b)):
        return "never" if not (math.isfinite(a) or math.isfinite(b)) else f"{a:{fmt}} / {b:{fmt}}"
    same = format(a, fmt) == format(b, fmt)
    return format(a, fmt) if same else f"{format(a, fmt)} / {format(b, fmt)}"


def markdown(
    published: PublishedTable,
    rows: Mapping[float, Sequence[Table1Row]],
    textbook: Sequence[Textbook],
    *,
    chosen_gravity: float,
) -> str:
    """``table1.md``: our Table I in the paper's layout, then every cell beside the paper's.

    Args:
        published: the printed table.
        rows: our rows by g [m/s^2], in the order of ``published.rows``.
        textbook: per design, the :func:`textbook_metrics` of the runs under ``chosen_gravity``.
        chosen_gravity: the g whose table is shown in the paper's layout [m/s^2].
    """
    gs = sorted(rows)
    ours = rows[chosen_gravity]
    header = "| | " + " | ".join(f"w0 = {r.w0:g} rad/s" for r in ours) + " |"
    rule = "|---|" + "---:|" * len(ours)
    out = [
        "# Table I, reproduced",
        "",
        f"Printed values: {published.source}, Table I.",
        "",
        f"## Ours, in the paper's layout (g = {chosen_gravity:g} m/s²)",
        "",
        header,
        rule,
    ]
    for key in FIELDS[1:]:
        label, unit, _ = LABELS[key]
        out.append(
            f"| {label} [{unit}] | " + " | ".join(_fmt(key, r.value(key)) for r in ours) + " |"
        )
    out += ["", "## As printed", "", header, rule]
    for key in FIELDS[1:]:
        label, unit = PRINTED_LABELS.get(key, LABELS[key][:2])
        out.append(
            f"| {label} [{unit}] | "
            + " | ".join(_published_fmt(key, r.value(key)) for r in published.rows)
            + " |"
        )
    out += [
        "",
        "## Beside the printed table",
        "",
        "Δ = ours − printed; ✓ where ours reproduces the printed value: h to its printed "
        f"digits (cut, not rounded), torques within {100 * TORQUE_RTOL:g} % or "
        f"{TORQUE_ATOL:g} N·m (the larger), settling times within {SETTLING_ATOL:g} s, "
        f"overshoots within {OVERSHOOT_ATOL:g}. ρ is 0 by design (errata.md, §1).",
        "",
        "| quantity | w0 [rad/s] | printed | "
        + " | ".join(f"ours, g = {g:g} | Δ" for g in gs)
        + " |",
        "|---|---:|---:|" + "---:|---|" * len(gs),
    ]
    cells = {g: compare(published, rows[g], g) for g in gs}
    order = sorted(
        range(len(cells[gs[0]])),
        key=lambda i: (FIELDS.index(cells[gs[0]][i].key), cells[gs[0]][i].w0),
    )
    for i in order:
        first = cells[gs[0]][i]
        label, unit, _ = LABELS[first.key]
        parts = [f"{label} [{unit}]", f"{first.w0:g}", _published_fmt(first.key, first.published)]
        for g in gs:
            parts += [_fmt(first.key, cells[g][i].ours), _diff_fmt(cells[g][i])]
        out.append("| " + " | ".join(parts) + " |")
    out += [
        "",
        f"## The textbook quantities, not in the paper (g = {chosen_gravity:g} m/s²)",
        "",
        "θ1 / θ2 where they differ.",
        "",
        header,
        rule,
        "| settling, ±5 % of the step [s] | "
        + " | ".join(_joint_pair(*t[0], ".3f") for t in textbook)
        + " |",
        "| steady-state offset θd − θ, mean of the last 10 % [rad] | "
        + " | ".join(_joint_pair(*t[2], ".1e") for t in textbook)
        + " |",
        "| overshoot, % of the step | "
        + " | ".join(_joint_pair(*t[1], ".3f") for t in textbook)
        + " |",
        "",
    ]
    return "\n".join(out)


def csv_text(published: PublishedTable, rows: Mapping[float, Sequence[Table1Row]]) -> str:
    """``table1.csv``: one line per (quantity, w0, g) with ours, printed, difference, verdict."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        [
            "quantity",
            "unit",
            "w0_rad_s",
            "g_m_s2",
            "published",
            "ours",
            "difference",
            "relative_difference_pct",
            "within_tolerance",
        ]
    )
    for g in sorted(rows):
        for c in compare(published, rows[g], g):
            rel = "" if not math.isfinite(c.relative) else f"{100 * c.relative:.4f}"
            w.writerow(
                [
                    c.key,
                    LABELS[c.key][1],
                    f"{c.w0:g}",
                    f"{g:g}",
                    repr(c.published),
                    repr(c.ours),
                    repr(c.difference),
                    rel,
                    "" if c.within is None else str(c.within).lower(),
                ]
            )
    return buf.getvalue()

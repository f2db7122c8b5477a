"""The comparison's table: one row per run, as markdown and CSV (offsets beside settling)."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence

from twolink_mj.experiments.compare.runner import RunSummary

COLUMNS = (
    ("maneuver", "maneuver", ""),
    ("limit", "τmax [N·m]", ""),
    ("controller", "controller", ""),
    ("status", "status", ""),
    ("settle1", "settle 1 [s]", ".3f"),
    ("offset1", "offset 1 [rad]", ".1e"),
    ("settle2", "settle 2 [s]", ".3f"),
    ("offset2", "offset 2 [rad]", ".1e"),
    ("overshoot1", "OS 1 [%]", ".2f"),
    ("overshoot2", "OS 2 [%]", ".2f"),
    ("peak_tau1", "peak τ1 (abs) [N·m]", ".1f"),
    ("peak_tau2", "peak τ2 (abs) [N·m]", ".1f"),
    ("violation_cmd", "viol. cmd [N·m]", ".1e"),
    ("violation_applied", "viol. applied [N·m]", ".1e"),
    ("at_limit_pct", "at limit [% calls]", ".1f"),
    ("failures", "solver failures", "d"),
    ("compute_median_us", "compute median [µs]", ".1f"),
    ("compute_p99_us", "compute p99 [µs]", ".1f"),
    ("period_ms", "period [ms]", "g"),
    ("final_error", "final error (abs) [rad]", ".1e"),
    ("track_rms1", "track RMS 1 [rad]", ".2e"),
    ("track_rms2", "track RMS 2 [rad]", ".2e"),
    ("track_max1", "track max 1 [rad]", ".2e"),
    ("track_max2", "track max 2 [rad]", ".2e"),
    ("tip_rms", "tip RMS [m]", ".2e"),
)


def row_values(s: RunSummary) -> dict[str, object]:
    """A summary as the flat columns of the table."""
    return {
        "maneuver": s.maneuver,
        "limit": s.limit,
        "controller": s.controller,
        "status": s.status,
        "settle1": s.settling[0],
        "settle2": s.settling[1],
        "offset1": s.offset[0],
        "offset2": s.offset[1],
        "overshoot1": s.overshoot_pct[0],
        "overshoot2": s.overshoot_pct[1],
        "peak_tau1": s.peak_tau[0],
        "peak_tau2": s.peak_tau[1],
        "violation_cmd": s.violation_cmd,
        "violation_applied": s.violation_applied,
        "at_limit_pct": s.at_limit_pct,
        "failures": s.failures,
        "compute_median_us": s.compute_median_us,
        "compute_p99_us": s.compute_p99_us,
        "period_ms": s.period_ms,
        "final_error": s.final_error,
        "track_rms1": s.track_rms[0],
        "track_rms2": s.track_rms[1],
        "track_max1": s.track_max[0],
        "track_max2": s.track_max[1],
        "tip_rms": s.tip_rms,
    }


# A tracking task's cells that hold a step's quantity: "n/a" in the markdown table.
STEP_ONLY = frozenset({"settle1", "settle2", "overshoot1", "overshoot2"})


def _fmt(value: object, spec: str) -> str:
    if isinstance(value, float) and not math.isfinite(value):
        return "—"
    return format(value, spec) if spec else str(value)


def _cell(s: RunSummary, key: str, value: object, spec: str) -> str:
    return "n/a" if s.moving and key in STEP_ONLY else _fmt(value, spec)


def table_markdown(summaries: Sequence[RunSummary]) -> str:
    """The comparison as a Markdown table ("—": did not settle, or no limit).

    Each joint's steady-state offset sits beside its settling time: a ±5 % band can be wider
    than the offset a run stops at. A tracking task's errors are θd(t) − θ(t); its settling
    and overshoot cells read "n/a" (a step's quantities).
    """
    head = "| " + " | ".join(c[1] for c in COLUMNS) + " |"
    rule = "|" + "|".join("---" if not c[2] else "---:" for c in COLUMNS) + "|"
    lines = [head, rule]
    for s in summaries:
        vals = row_values(s)
        lines.append("| " + " | ".join(_cell(s, k, vals[k], f) for k, _, f in COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def table_csv(summaries: Sequence[RunSummary]) -> str:
    """The comparison as CSV, full precision, empty cells for NaN."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([c[0] for c in COLUMNS])
    for s in summaries:
        vals = row_values(s)
        writer.writerow(
            [
                "" if isinstance(v, float) and not math.isfinite(v) else v
                for v in (vals[c[0]] for c in COLUMNS)
            ]
        )
    return buf.getvalue()

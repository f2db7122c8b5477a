"""A run's metrics as a markdown table that reads at a glance.

A row per quantity, a column per joint and the unit in its own column (``metrics.json`` keeps
the raw keys).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from twolink_mj.sim.metrics import JointMetrics, RunMetrics

# (label, unit, the joint's value): the rows of the per-joint table, in reading order. No "|" in
# a label: it would end the markdown cell.
JOINT_ROWS: tuple[tuple[str, str, Callable[[JointMetrics], object]], ...] = (
    ("settling time", "s", lambda j: j.settling_time),
    ("settled", "", lambda j: j.settled),
    ("settling band ±", "rad", lambda j: j.band_halfwidth),
    ("overshoot", "rad", lambda j: j.overshoot),
    ("overshoot", "% of the step", lambda j: j.overshoot_pct),
    ("steady-state offset θd − θ", "rad", lambda j: j.offset),
    ("final error θd − θ", "rad", lambda j: j.final_error),
    ("IAE, ∫ abs(θd − θ) dt", "rad·s", lambda j: j.iae),
    ("commanded τ, min", "N·m", lambda j: j.tau_min),
    ("commanded τ, max", "N·m", lambda j: j.tau_max),
    ("peak applied abs(τ)", "N·m", lambda j: j.peak_tau),
    ("time at the torque limit", "s", lambda j: j.time_at_limit),
    ("hunting", "", lambda j: j.hunting),
    ("drift, last 10 %", "rad/s", lambda j: j.drift_rate),
)
# Shown as "n/a" for a moving reference (defined for a step only).
STEP_ROWS = frozenset({"settling time", "settled", "settling band ±", "overshoot"})
HEADER = ("| | joint 1 | joint 2 | unit |", "|---|--:|--:|---|")


def shown(value: object) -> str:
    """A cell: 4 significant digits, yes/no for a flag, "–" for a missing or NaN number."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if value is None:
        return "–"
    if isinstance(value, float):
        return "–" if not math.isfinite(value) else f"{value:.4g}"
    return str(value)


def _row(label: str, values: tuple[object, object], unit: str) -> str:
    return f"| {label} | {shown(values[0])} | {shown(values[1])} | {unit} |"


def metrics_markdown(metrics: RunMetrics, *, title: str = "Metrics") -> str:
    """The metrics of one run, every number beside its unit.

    A status line, the per-joint table and, for a tracking run, the tracking table.

    Args:
        metrics: the run's metrics.
        title: the section heading.
    """
    state = "diverged" if metrics.diverged else "complete" if metrics.complete else "interrupted"
    j1, j2 = metrics.joints
    lines = [f"## {title}", "", f"{metrics.duration:.4g} s simulated, {state}.", "", *HEADER]
    band = f"±{100 * j1.band:g} % of the {j1.band_reference} size"
    for label, unit, value in JOINT_ROWS:
        shown_label = f"{label} ({band})" if label == "settling time" else label
        if metrics.moving and label in STEP_ROWS:
            lines.append(_row(shown_label, ("n/a", "n/a"), unit))
        else:
            lines.append(_row(shown_label, (value(j1), value(j2)), unit))
    if metrics.moving:
        lines += ["", "n/a: the reference moves; errors are θd(t) − θ(t)."]
    tr = metrics.tracking
    if tr is not None:
        lines += ["", f"### Tracking, from t = {tr.transient:g} s ({tr.rows} rows)", "", *HEADER]
        lines += [
            _row("RMS error θd − θ", tr.rms, "rad"),
            _row("largest abs(θd − θ)", tr.max, "rad"),
            _row("peak applied abs(τ)", tr.peak_tau, "N·m"),
            _row("tip RMS error (both joints)", (tr.tip_rms, None), "m"),
            _row("tip largest error (both joints)", (tr.tip_max, None), "m"),
        ]
    return "\n".join(lines) + "\n"

"""Figures of the controller comparison (matplotlib, Agg backend, PNG files).

One figure per question, each a grid with one panel row per maneuver and grouped bars: one
group per controller, one bar per torque limit.

* ``settling_overshoot.png``: settling time of the slower joint and the larger overshoot, for
  the point-to-point moves;
* ``tracking.png``: RMS and largest tracking error of the worse joint, for the tracking tasks
  (written only when some ran);
* ``torque.png``: peak applied |τ| and the share of control calls at the limit;
* ``violation.png``: the largest commanded and applied |τ| past the limit, or the words "no
  violation in any run" when no run went past its limit;
* ``compute.png``: compute time per control call, median and 99th percentile, with each
  controller's control period.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from twolink_mj.experiments.compare.runner import RunSummary  # noqa: E402
from twolink_mj.runs.staging import atomic_write  # noqa: E402

Metric = Callable[[RunSummary], float]


def _keys(summaries: Sequence[RunSummary]) -> tuple[list[str], list[str], list[str]]:
    maneuvers = list(dict.fromkeys(s.maneuver for s in summaries))
    limits = list(dict.fromkeys(s.limit for s in summaries))
    controllers = list(dict.fromkeys(s.controller for s in summaries))
    return maneuvers, limits, controllers


def _bars(
    ax: plt.Axes,
    summaries: Sequence[RunSummary],
    maneuver: str,
    metric: Metric,
    limits: list[str],
    controllers: list[str],
    *,
    log: bool = False,
) -> None:
    width = 0.8 / max(len(limits), 1)
    x = np.arange(len(controllers))
    by_key = {(s.limit, s.controller): s for s in summaries if s.maneuver == maneuver}
    drawn: list[float] = []
    for i, lim in enumerate(limits):
        vals = [metric(by_key[(lim, c)]) if (lim, c) in by_key else np.nan for c in controllers]
        drawn += vals
        ax.bar(x + (i - (len(limits) - 1) / 2) * width, vals, width, label=f"τmax {lim}")
    ax.set_xticks(x, controllers, rotation=30, ha="right", fontsize=8)
    # A log axis needs a positive bar (only "none" limits leave the violation panels empty).
    if log and any(np.isfinite(v) and v > 0 for v in drawn):
        ax.set_yscale("log")
    elif log:
        ax.text(0.5, 0.5, "none", transform=ax.transAxes, ha="center", va="center", color="0.4")
    ax.grid(axis="y", alpha=0.3)


def _figure(
    path: Path,
    summaries: Sequence[RunSummary],
    panels: Sequence[tuple[str, Metric, bool]],
    title: str,
) -> Path:
    maneuvers, limits, controllers = _keys(summaries)
    fig, axes = plt.subplots(
        len(maneuvers),
        len(panels),
        figsize=(5.5 * len(panels), 2.8 * len(maneuvers) + 0.8),
        squeeze=False,
    )
    for r, maneuver in enumerate(maneuvers):
        for c, (label, metric, log) in enumerate(panels):
            ax = axes[r, c]
            _bars(ax, summaries, maneuver, metric, limits, controllers, log=log)
            ax.set_title(f"{maneuver}: {label}", fontsize=9)
    axes[0, -1].legend(fontsize=7, loc="best")
    fig.suptitle(title)
    fig.tight_layout()

    def write(tmp: Path) -> None:
        fig.savefig(tmp, dpi=100, format="png")

    try:
        return atomic_write(path, write)
    finally:
        plt.close(fig)


def _or(value: float, fill: float) -> float:
    return value if np.isfinite(value) else fill


def _past(value: float) -> float:
    """A violation as a bar: NaN (no limit) and 0 (none) draw none; a log axis has no 0."""
    return value if np.isfinite(value) and value > 0 else np.nan


def violated(summaries: Sequence[RunSummary]) -> bool:
    """True when some run commanded or applied a torque past its limit."""
    return any(
        np.isfinite(v) and v > 0 for s in summaries for v in (s.violation_cmd, s.violation_applied)
    )


def no_violation_figure(summaries: Sequence[RunSummary]) -> Figure:
    """The violation figure when no run went past its limit: words instead of empty bars."""
    limited = sum(1 for s in summaries if np.isfinite(s.violation_cmd))
    fig = plt.figure(figsize=(7, 2.4))
    fig.text(0.5, 0.62, "no violation in any run", ha="center", va="center", fontsize=20)
    fig.text(
        0.5,
        0.3,
        f"commanded and applied |τ| stayed within the limit in all {limited} runs with one "
        f"({len(summaries) - limited} without a limit)",
        ha="center",
        va="center",
        fontsize=9,
        color="0.3",
    )
    fig.suptitle("Constraint violation")
    return fig


def _no_violation(path: Path, summaries: Sequence[RunSummary]) -> Path:
    fig = no_violation_figure(summaries)

    def write(tmp: Path) -> None:
        fig.savefig(tmp, dpi=100, format="png")

    try:
        return atomic_write(path, write)
    finally:
        plt.close(fig)


def write_figures(out: str | Path, summaries: Sequence[RunSummary]) -> list[Path]:
    """Write the comparison's figures into ``out``; returns their paths.

    A run that did not settle has no bar in the settling panel.
    """
    out = Path(out)
    by_period: dict[float, list[str]] = {}
    for c, p in dict((s.controller, s.period_ms) for s in summaries).items():
        by_period.setdefault(p, []).append(c)
    # The most common period is "the rest"; others are named.
    common = max(by_period, key=lambda p: len(by_period[p]))
    periods = "; ".join(
        [f"{', '.join(cs)}: {p:g} ms" for p, cs in by_period.items() if p != common]
        + [f"{'others' if len(by_period) > 1 else 'all'}: {common:g} ms"]
    )
    moves = [s for s in summaries if not np.any(np.isfinite(s.track_rms))]
    tracks = [s for s in summaries if np.any(np.isfinite(s.track_rms))]
    files = [
        _figure(
            out / "settling_overshoot.png",
            moves or summaries,
            (
                (
                    "settling time, slower joint [s] (no bar: not settled)",
                    lambda s: s.settle,
                    False,
                ),
                ("overshoot, larger joint [% of step]", lambda s: max(s.overshoot_pct), False),
            ),
            "Settling (±band) and overshoot",
        ),
        _figure(
            out / "torque.png",
            summaries,
            (
                ("peak applied |τ| [N·m]", lambda s: max(s.peak_tau), False),
                ("control calls at the limit [%]", lambda s: _or(s.at_limit_pct, 0.0), False),
            ),
            "Torque",
        ),
        _figure(
            out / "violation.png",
            summaries,
            (
                ("commanded |τ| past limit [N·m]", lambda s: _past(s.violation_cmd), True),
                ("applied |τ| past limit [N·m]", lambda s: _past(s.violation_applied), True),
            ),
            "Constraint violation (no bar: none, or no limit)",
        )
        if violated(summaries)
        else _no_violation(out / "violation.png", summaries),
        _figure(
            out / "compute.png",
            summaries,
            (
                ("compute per call, median [µs]", lambda s: s.compute_median_us, True),
                ("compute per call, p99 [µs]", lambda s: s.compute_p99_us, True),
            ),
            f"Controller compute time per call (control periods: {periods})",
        ),
    ]
    if tracks:
        files.insert(
            1,
            _figure(
                out / "tracking.png",
                tracks,
                (
                    ("RMS tracking error, worse joint [rad]", lambda s: max(s.track_rms), True),
                    ("largest tracking error, worse joint [rad]", lambda s: max(s.track_max), True),
                ),
                "Tracking error (after the transient window)",
            ),
        )
    return files

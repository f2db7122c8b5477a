"""Figures of the runs themselves: θ(t) and τ(t) of every controller overlaid, per maneuver.

``overlay_<maneuver>.png`` has one row per torque limit and four panels: θ1, θ2 with θd
dashed, applied τ1, τ2 with the limit ±τmax drawn. Each controller has its colour
(:mod:`twolink_mj.experiments.compare.colors`), the same as in ``compare.rrd``.

The figures are drawn from :class:`OverlayPanel` data, built from the runs' trajectories by
:func:`overlay_panels`; the tests check those arrays against the trajectories and the lines
drawn against the arrays.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from twolink_mj.experiments.compare.colors import controller_color, mpl  # noqa: E402
from twolink_mj.experiments.compare.runner import CompareRun  # noqa: E402
from twolink_mj.plant.torque_box import limit_label  # noqa: E402
from twolink_mj.runs.staging import atomic_write  # noqa: E402


@dataclasses.dataclass(frozen=True)
class Curve:
    """One controller's run in a panel row.

    Attributes:
        controller: its name.
        t: time [s], (n,).
        q: joint angles [rad], (n, 2).
        q_target: θd [rad], (n, 2).
        tau: applied torques [N m], (n, 2).
        status: ``"complete"`` or ``"diverged"``.
    """

    controller: str
    t: np.ndarray
    q: np.ndarray
    q_target: np.ndarray
    tau: np.ndarray
    status: str


@dataclasses.dataclass(frozen=True)
class OverlayPanel:
    """One row of a maneuver's figure: the runs under one torque limit.

    Attributes:
        maneuver: the maneuver's name.
        limit: the limit's label, ``"none"`` without one.
        tau_max: the limit of each joint [N m], or None.
        curves: one per controller, in the runs' order.
    """

    maneuver: str
    limit: str
    tau_max: tuple[float, float] | None
    curves: tuple[Curve, ...]


def overlay_panels(runs: Sequence[CompareRun]) -> dict[str, list[OverlayPanel]]:
    """``{maneuver: [one panel row per limit]}``, in the order the runs came."""
    rows: dict[tuple[str, str], list[CompareRun]] = {}
    for run in runs:
        rows.setdefault((run.maneuver.name, limit_label(run.limits)), []).append(run)
    out: dict[str, list[OverlayPanel]] = {}
    for (maneuver, limit), group in rows.items():
        lim = group[0].limits
        curves = tuple(
            Curve(
                r.controller,
                r.trajectory.t,
                r.trajectory.q,
                r.trajectory.q_target,
                r.trajectory.tau_applied,
                r.status,
            )
            for r in group
        )
        panel = OverlayPanel(maneuver, limit, None if lim is None else lim.tau_max, curves)
        out.setdefault(maneuver, []).append(panel)
    return out


def overlay_figure(panels: Sequence[OverlayPanel]) -> Figure:
    """The figure of one maneuver: a row per limit, θ1, θ2, τ1, τ2 in columns."""
    fig, axes = plt.subplots(
        len(panels), 4, figsize=(16, 2.9 * len(panels) + 0.9), squeeze=False, sharex=True
    )
    for row, panel in zip(axes, panels, strict=True):
        for c in panel.curves:
            color = mpl(controller_color(c.controller))
            label = c.controller + (" (diverged)" if c.status != "complete" else "")
            for j in range(2):
                row[j].plot(c.t, c.q[:, j], color=color, lw=1.4, label=label)
                row[2 + j].plot(c.t, c.tau[:, j], color=color, lw=1.1, label=label)
        first = panel.curves[0]
        for j in range(2):
            row[j].plot(first.t, first.q_target[:, j], "k--", lw=0.9, label="θd")
            row[j].set_ylabel(f"θ{j + 1} [rad]")
            row[2 + j].set_ylabel(f"τ{j + 1} applied [N·m]")
            if panel.tau_max is not None:
                for sign in (1, -1):
                    row[2 + j].axhline(
                        sign * panel.tau_max[j], color="0.3", ls=":", lw=1.2,
                        label=f"±τmax = {panel.tau_max[j]:g}" if sign > 0 else None,
                    )  # fmt: skip
        limit = "no limit" if panel.tau_max is None else f"τmax {panel.limit} N·m"
        for ax, what in zip(row, ("θ1", "θ2", "τ1", "τ2"), strict=True):
            ax.set_title(f"{panel.maneuver}, {limit}: {what}", fontsize=9)
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    # One legend for the figure, outside the panels, so that no entry is hidden.
    handles, labels = axes[0, 0].get_legend_handles_labels()
    h2, l2 = axes[0, 2].get_legend_handles_labels()
    seen = dict(zip(labels, handles, strict=True))
    seen.update((lab, h) for lab, h in zip(l2, h2, strict=True) if lab.startswith("±τmax"))
    fig.legend(
        list(seen.values()), list(seen), loc="lower center", ncol=min(len(seen), 8), fontsize=8
    )
    fig.suptitle(f"{panels[0].maneuver}: θ(t) and applied τ(t) of every controller")
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return fig


def write_overlays(out: str | Path, runs: Sequence[CompareRun]) -> list[Path]:
    """Write ``overlay_<maneuver>.png`` for each maneuver into ``out``; returns their paths."""
    out = Path(out)
    paths = []
    for maneuver, panels in overlay_panels(runs).items():
        fig = overlay_figure(panels)

        def write(tmp: Path, fig: Figure = fig) -> None:
            fig.savefig(tmp, dpi=90, format="png")

        try:
            paths.append(atomic_write(out / f"overlay_{maneuver}.png", write))
        finally:
            plt.close(fig)
    return paths

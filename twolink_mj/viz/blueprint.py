"""The default layout of a run's recording: the 3D arm beside the stacked plots.

:func:`entity`, :func:`eye_controls` and :func:`trail_ranges` also serve the comparison's
layout (:mod:`twolink_mj.experiments.compare.recording`), where several runs overlay.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import rerun.blueprint as rrb

from twolink_mj.viz.scene_log import TIMELINE, TRAIL, WORLD, ArmScene

# Plot entity (relative to a run's prefix) -> view title.
PLOT_VIEWS: dict[str, str] = {
    "plots/angle/joint1": "joint 1: θ and θd [rad]",
    "plots/angle/joint2": "joint 2: θ and θd [rad]",
    "plots/error": "error θd − θ [rad]",
    "plots/v": "synthetic control v [rad/s²]",
    "plots/torque": "torque τ, commanded and applied [N·m]",
    "plots/tip": "tip position [m]",
}
INFO = "info"
PLOT_COLUMNS = 2
"""Plot views per row: three rows of two leave each plot a third of the height, room for every
legend entry (τ has four) and for several ticks on each axis."""


def entity(prefix: str, path: str) -> str:
    """The absolute entity path of ``path`` in the run logged under ``prefix``."""
    prefix = prefix.strip("/")
    return f"/{prefix}/{path}" if prefix else f"/{path}"


def eye_controls(scene: ArmScene | None) -> rrb.EyeControls3D | None:
    """The 3D view's initial eye: the model's first camera, or None (rerun's default)."""
    if scene is None or scene.eye is None:
        return None
    position, target, up = (np.asarray(v, dtype=np.float32) for v in scene.eye)
    return rrb.EyeControls3D(
        kind=rrb.Eye3DKind.Orbital, position=position, look_target=target, eye_up=up
    )


def trail_ranges(prefixes: Sequence[str]) -> Mapping[Any, Any]:
    """Show each trail from the start up to the cursor, so it grows as the run plays."""
    since_start = rrb.VisibleTimeRanges(
        timeline=TIMELINE,
        start=rrb.TimeRangeBoundary.infinite(),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )
    return {entity(p, f"{WORLD}/{TRAIL}"): since_start for p in prefixes}


def recording_blueprint(*, scene: ArmScene | None = None) -> rrb.Blueprint:
    """The default blueprint of one run.

    Args:
        scene: the model's scene, for the initial camera (the MJCF's first camera).

    Returns:
        3D view on the left (with the texts below it), one plot view per quantity on the right,
        :data:`PLOT_COLUMNS` to a row, each with its legend shown in a corner.
    """
    spatial = rrb.Spatial3DView(
        origin="/", name="arm", eye_controls=eye_controls(scene), overrides=trail_ranges([""])
    )
    plots = [
        rrb.TimeSeriesView(
            origin="/",
            contents=[entity("", path)],
            name=title,
            plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.RightTop, visible=True),
        )
        for path, title in PLOT_VIEWS.items()
    ]
    rows = [
        rrb.Horizontal(*plots[i : i + PLOT_COLUMNS]) for i in range(0, len(plots), PLOT_COLUMNS)
    ]
    texts = [rrb.TextDocumentView(origin=entity("", INFO), name="metrics and parameters")]
    left = rrb.Vertical(spatial, rrb.Tabs(*texts), row_shares=[3, 2])
    return rrb.Blueprint(
        rrb.Horizontal(left, rrb.Vertical(*rows), column_shares=[2, 3]),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
    )

"""The comparison's recording: every run under ``runs/<maneuver>/tau_<limit>/<controller>/``.

One tab per maneuver and limit, in which the runs overlay in every plot and in the 3D view, each
controller in its colour (:mod:`twolink_mj.experiments.compare.colors`), with the table of its
runs under the 3D view. The entity layout is in ``docs/compare.md`` ("The recording").
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from twolink_mj.experiments.compare.colors import controller_color
from twolink_mj.experiments.compare.runner import CompareRun
from twolink_mj.experiments.compare.table import table_markdown
from twolink_mj.plant.mjcf import load_model
from twolink_mj.plant.torque_box import limit_label
from twolink_mj.runs.staging import atomic_write
from twolink_mj.sim.trajectory import decimated
from twolink_mj.viz.blueprint import eye_controls, trail_ranges
from twolink_mj.viz.recording import APPLICATION_ID, TIMELINE
from twolink_mj.viz.scene_log import (
    GHOST,
    GHOST_RGBA,
    TRAIL,
    WORLD,
    ArmScene,
    log_body_motion,
    log_geoms,
    log_trail,
    time_column,
)

# The recording keeps one row in this many of each trajectory (10 ms at the MJCF's 1 ms step):
# 128 runs at full rate make a 130 MB file, and 10 ms still resolves every transient here.
RECORDING_STRIDE = 10
TARGET_COLOR = (150, 150, 150)
LIMIT_COLOR = (90, 90, 90)
# Plot entity (relative to a run's prefix) -> view title, in the order the tab stacks them.
PLOTS: dict[str, str] = {
    "plots/angle/joint1": "θ1 [rad]",
    "plots/angle/joint2": "θ2 [rad]",
    "plots/tau_applied/joint1": "τ1 applied [N·m]",
    "plots/tau_applied/joint2": "τ2 applied [N·m]",
    "plots/compute_us": "compute per control call [µs]",
}


def group_of(run: CompareRun) -> str:
    """``runs/<maneuver>/tau_<limit>``: the entity path of the run's tab."""
    return f"runs/{run.maneuver.name}/tau_{limit_label(run.limits)}"


def _series(
    rec: rr.RecordingStream, path: str, name: str, color, index, values: np.ndarray, width=1.5
) -> None:
    values = np.asarray(values, dtype=float)
    cols = 1 if values.ndim == 1 else values.shape[1]
    names = [name] if cols == 1 else [f"{name} {k + 1}" for k in range(cols)]
    colors = [color] * cols if not isinstance(color, list) else color
    rec.log(path, rr.SeriesLines(names=names, colors=colors, widths=[width] * cols), static=True)
    rec.send_columns(
        path,
        indexes=index,
        columns=rr.Scalars.columns(scalars=values.ravel()).partition(
            np.full(values.shape[0], cols)
        ),
    )


def log_run(
    rec: rr.RecordingStream,
    run: CompareRun,
    *,
    stride: int = RECORDING_STRIDE,
    scene: ArmScene | None = None,
) -> None:
    """Log one run under ``runs/<maneuver>/tau_<limit>/<controller>/``.

    θ and the applied torques, one row in ``stride``; the controller's compute time [µs] and
    its at-limit and fallback flags at every call, since a 1 ms controller's compute-time spikes
    are what its p99 is made of. With ``scene``, the arm in the controller's colour and its tip
    trail.
    """
    prefix = f"runs/{run.name}/"
    color = controller_color(run.controller)
    traj, record = run.trajectory, run.record
    light = decimated(traj, stride)
    n_calls = min(record.n, (traj.n - 1) // traj.control_every + 1)
    rows = [time_column(light.t)]
    calls = [rr.TimeColumn(TIMELINE, duration=traj.t[:: traj.control_every][:n_calls])]
    name = run.controller
    for j in range(2):
        _series(rec, f"{prefix}plots/angle/joint{j + 1}", name, color, rows, light.q[:, j], 2.0)
        _series(
            rec, f"{prefix}plots/tau_applied/joint{j + 1}", name, color, rows,
            light.tau_applied[:, j],
        )  # fmt: skip
    _series(rec, f"{prefix}plots/compute_us", name, color, calls, 1e6 * record.compute_s[:n_calls])
    at_limit = np.any(record.at_limit[:n_calls], axis=1).astype(float)
    _series(rec, f"{prefix}plots/at_limit", name, color, calls, at_limit)
    _series(rec, f"{prefix}plots/fallback", name, color, calls, record.fallback[:n_calls])
    if scene is not None:
        world = f"{prefix}{WORLD}"
        log_geoms(rec, scene, world, tint=(*color, 255))
        log_body_motion(rec, scene, world, light.t, light.q)
        tip = np.column_stack([light.tip[:, 0], np.zeros(light.n), light.tip[:, 1]])
        log_trail(rec, f"{world}/{TRAIL}", rows[0], tip, color=(*color, 255))


def _log_group(
    rec: rr.RecordingStream, group: Sequence[CompareRun], scene: ArmScene | None, stride: int
) -> None:
    """What a tab shares: θd, the limit, the ghost and the table of its runs."""
    root = group_of(group[0])
    light = decimated(group[0].trajectory, stride)
    rows = [time_column(light.t)]
    for j in range(2):
        _series(rec, f"{root}/target/joint{j + 1}", "θd", TARGET_COLOR, rows, light.q_target[:, j])
    limits = group[0].limits
    if limits is not None:
        ends = [time_column(np.array([light.t[0], light.t[-1]]))]
        for j in range(2):
            tau = limits.tau_max[j]
            _series(
                rec, f"{root}/limit/joint{j + 1}", "τmax", [LIMIT_COLOR, LIMIT_COLOR], ends,
                np.array([[tau, -tau], [tau, -tau]]), 1.0,
            )  # fmt: skip
    if scene is not None:
        ghost = f"{root}/{WORLD}/{GHOST}"
        log_geoms(rec, scene, ghost, tint=GHOST_RGBA, moving_only=True)
        log_body_motion(rec, scene, ghost, light.t, light.q_target)
    rec.log(
        f"{root}/table",
        rr.TextDocument(
            table_markdown([r.summary() for r in group]), media_type=rr.MediaType.MARKDOWN
        ),
        static=True,
    )


def groups(runs: Sequence[CompareRun]) -> dict[str, list[CompareRun]]:
    """The runs by tab (``runs/<maneuver>/tau_<limit>``), in the order they came."""
    out: dict[str, list[CompareRun]] = {}
    for run in runs:
        out.setdefault(group_of(run), []).append(run)
    return out


def compare_blueprint(
    runs: Sequence[CompareRun], *, scene: ArmScene | None = None
) -> rrb.Blueprint:
    """One tab per maneuver and limit: the arms and the table on the left, the plots right."""
    tabs = []
    for root, group in groups(runs).items():
        prefixes = [f"runs/{r.name}" for r in group]
        spatial = rrb.Spatial3DView(
            origin="/",
            contents=[f"/{root}/**", f"- /{root}/*/plots/**", f"- /{root}/target/**"],
            name="arms",
            eye_controls=eye_controls(scene),
            overrides=trail_ranges(prefixes),
        )
        shared = {"plots/angle/joint1": "target/joint1", "plots/angle/joint2": "target/joint2"}
        shared |= {"plots/tau_applied/joint1": "limit/joint1"}
        shared |= {"plots/tau_applied/joint2": "limit/joint2"}
        plots = [
            rrb.TimeSeriesView(
                origin="/",
                contents=[f"/{p}/{path}" for p in prefixes]
                + ([f"/{root}/{shared[path]}"] if path in shared else []),
                name=title,
                plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.LeftBottom, visible=True),
            )
            for path, title in PLOTS.items()
        ]
        table = rrb.TextDocumentView(origin=f"/{root}/table", name="runs (metrics, units)")
        maneuver, limit = group[0].maneuver.name, limit_label(group[0].limits)
        tabs.append(
            rrb.Horizontal(
                rrb.Vertical(spatial, table, row_shares=[3, 2]),
                rrb.Vertical(*plots),
                column_shares=[2, 3],
                name=f"{maneuver} · τmax {limit}",
            )
        )
    return rrb.Blueprint(
        rrb.Tabs(*tabs),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
    )


def write_compare_recording(
    path: str | Path,
    runs: Sequence[CompareRun],
    *,
    stride: int = RECORDING_STRIDE,
    model: mujoco.MjModel | None = None,
) -> Path:
    """All runs in one ``.rrd`` on one timeline, with its blueprint, written atomically.

    Args:
        path: the file.
        runs: the comparison's runs.
        stride: trajectory rows kept per logged row (the controller series keep every call).
        model: the arm drawn in the 3D views; None is the package's MJCF.
    """
    scene = ArmScene.from_model(model if model is not None else load_model())

    def write(tmp: Path) -> None:
        rec = rr.RecordingStream(APPLICATION_ID)
        rec.save(tmp, default_blueprint=compare_blueprint(runs, scene=scene))
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for group in groups(runs).values():
            _log_group(rec, group, scene, stride)
            for run in group:
                log_run(rec, run, stride=stride, scene=scene)
        rec.flush()
        rec.disconnect()

    return atomic_write(Path(path), write)

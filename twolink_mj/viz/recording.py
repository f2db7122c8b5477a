"""A run in rerun: the 3D arm, the plots, the parameters and metrics, on the ``sim_time`` timeline.

:func:`write_recording` writes one run to an ``.rrd``; :class:`RunLog` logs a run in pieces
(one ``send_columns`` per entity and chunk: one ``rr.log`` per step would cost about 200 µs).
The entity layout (``world/...``, ``plots/...``, ``info``) is in ``docs/api.md``, "Writing a
recording". Streaming while a run runs is :mod:`twolink_mj.viz.live`; the server that hosts it,
:mod:`twolink_mj.viz.rerun_server`.
"""

from __future__ import annotations

import dataclasses
import os
import uuid
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import NDArray

from twolink_mj.errors import WriteFailed
from twolink_mj.plant.mjcf import load_model
from twolink_mj.runs.staging import atomic_write
from twolink_mj.sim.metrics import RunMetrics
from twolink_mj.sim.trajectory import Trajectory
from twolink_mj.viz.blueprint import INFO, entity, recording_blueprint
from twolink_mj.viz.metrics_table import metrics_markdown
from twolink_mj.viz.scene_log import (
    GHOST,
    GHOST_RGBA,
    TIMELINE,
    TRAIL,
    WORLD,
    ArmScene,
    log_body_motion,
    log_geoms,
    log_trail,
    time_column,
)

__all__ = [
    "APPLICATION_ID",
    "TIMELINE",
    "RunContent",
    "RunLog",
    "Series",
    "log_text",
    "log_trajectory",
    "markdown_table",
    "new_stream",
    "plot_series",
    "write_recording",
]

Array = NDArray[np.float64]
APPLICATION_ID = "twolink_mj"
Color = tuple[int, int, int]

JOINT_COLORS: tuple[Color, Color] = ((31, 119, 180), (255, 127, 14))
TARGET_COLOR: Color = (150, 150, 150)
TIP_COLORS: tuple[Color, Color] = ((44, 160, 44), (148, 103, 189))


@dataclasses.dataclass(frozen=True)
class Series:
    """One line of a plot.

    Attributes:
        name: legend label.
        color: RGB, 0-255.
        values: one value per trajectory row, (n,).
        width: line width [ui points].
    """

    name: str
    color: Color
    values: np.ndarray
    width: float = 1.5


def _lighter(color: Color, amount: float) -> Color:
    r, g, b = (int(round(c + (255 - c) * amount)) for c in color)
    return r, g, b


def plot_series(
    traj: Trajectory,
    *,
    label: str = "",
    color: Color | None = None,
    ideal: Array | None = None,
) -> dict[str, list[Series]]:
    """The series of every plot entity of a run.

    Args:
        traj: the run.
        ideal: the ideal linear loop's angles on the run's rows [rad], (n, 2), plotted beside
            θ; None for a controller that promises none.
        label: prefix of every legend label (a run's name in a comparison).
        color: one colour for the whole run (shades of it tell the series apart); None uses
            a colour per joint.

    Returns:
        Plot entity path (relative to the run's prefix) -> its series.
    """
    tag = f"{label}: " if label else ""
    joint = JOINT_COLORS if color is None else (color, _lighter(color, 0.45))
    target = TARGET_COLOR if color is None else _lighter(color, 0.7)
    tip = TIP_COLORS if color is None else joint
    out: dict[str, list[Series]] = {}
    for i in range(2):
        n = i + 1
        angle = [
            Series(f"{tag}θ{n}", joint[i], traj.q[:, i], 2.0),
            Series(f"{tag}θd{n}", target, traj.q_target[:, i]),
        ]
        if ideal is not None:
            shade = _lighter(joint[i], 0.55)
            angle.append(Series(f"{tag}θ{n} ideal linear", shade, ideal[:, i], 1.0))
        out[f"plots/angle/joint{n}"] = angle
    error = traj.q_target - traj.q
    out["plots/error"] = [Series(f"{tag}e{i + 1}", joint[i], error[:, i]) for i in range(2)]
    if traj.v is not None:
        out["plots/v"] = [Series(f"{tag}v{i + 1}", joint[i], traj.v[:, i]) for i in range(2)]
    out["plots/torque"] = [
        s
        for i in range(2)
        for s in (
            Series(f"{tag}τ{i + 1} commanded", joint[i], traj.tau[:, i], 2.0),
            Series(f"{tag}τ{i + 1} applied", _lighter(joint[i], 0.55), traj.tau_applied[:, i], 1.0),
        )
    ]
    out["plots/tip"] = [
        Series(f"{tag}tip x", tip[0], traj.tip[:, 0]),
        Series(f"{tag}tip y", tip[1], traj.tip[:, 1]),
    ]
    if traj.tip_target is not None:
        out["plots/tip"] += [
            Series(f"{tag}tip x reference", target, traj.tip_target[:, 0]),
            Series(f"{tag}tip y reference", target, traj.tip_target[:, 1]),
        ]
    return out


def _join(prefix: str, path: str) -> str:
    return entity(prefix, path).lstrip("/")


class RunLog:
    """One run logged in pieces; in one piece or in many, the run holds the same data.

    :meth:`begin` logs the static parts, :meth:`rows` each chunk of consecutive rows, :meth:`end`
    what needs the whole run.

    Args:
        rec: where to log.
        prefix: entity path under which the run goes, e.g. ``"runs/w0-8"``; empty for one run.
        scene: the plant's scene to draw; None logs the plots only.
        label: prefix of the legend labels (a run's name in a comparison).
        color: one colour for the run's series and arm; None keeps the joint and MJCF colours.
    """

    def __init__(
        self,
        rec: rr.RecordingStream,
        *,
        prefix: str = "",
        scene: ArmScene | None = None,
        label: str = "",
        color: Color | None = None,
    ) -> None:
        self.rec, self.prefix, self.scene, self.label, self.color = rec, prefix, scene, label, color
        self.world = _join(prefix, WORLD)
        self.last: tuple[Array, Array] | None = None  # the last row's (q, θd) logged

    def _series(self, traj: Trajectory, ideal: Array | None) -> dict[str, list[Series]]:
        return plot_series(traj, label=self.label, color=self.color, ideal=ideal)

    def begin(self, first: Trajectory, ideal: Array | None = None) -> None:
        """The static parts: the plots' names and colours, the arm's and the ghost's geoms.

        Args:
            first: the first rows (which series exist: v, the tip reference).
            ideal: the ideal loop's angles on those rows [rad], or None.
        """
        for path, series in self._series(first, ideal).items():
            self.rec.log(
                _join(self.prefix, path),
                rr.SeriesLines(
                    names=[s.name for s in series],
                    colors=[s.color for s in series],
                    widths=[s.width for s in series],
                ),
                static=True,
            )
        if self.scene is not None:
            tint = None if self.color is None else (*self.color, 255)
            log_geoms(self.rec, self.scene, self.world, tint=tint)
            log_geoms(
                self.rec, self.scene, f"{self.world}/{GHOST}", tint=GHOST_RGBA, moving_only=True
            )

    def rows(self, part: Trajectory, ideal: Array | None = None) -> None:
        """The time-varying data of consecutive rows (``part.t`` goes on from the last call's).

        Args:
            part: the rows.
            ideal: the ideal loop's angles on those rows [rad], (part.n, 2), or None.
        """
        if part.n == 0:
            return
        times = time_column(part.t)
        for path, series in self._series(part, ideal).items():
            values = np.column_stack([s.values for s in series]).astype(float)
            self.rec.send_columns(
                _join(self.prefix, path),
                indexes=[times],
                columns=rr.Scalars.columns(scalars=values.ravel()).partition(
                    np.full(part.n, values.shape[1])
                ),
            )
        if self.scene is not None:
            q_prev, target_prev = (None, None) if self.last is None else self.last
            log_body_motion(self.rec, self.scene, self.world, part.t, part.q, previous=q_prev)
            log_body_motion(
                self.rec, self.scene, f"{self.world}/{GHOST}", part.t, part.q_target,
                previous=target_prev,
            )  # fmt: skip
            tip = np.column_stack([part.tip[:, 0], np.zeros(part.n), part.tip[:, 1]])
            log_trail(self.rec, f"{self.world}/{TRAIL}", times, tip, style=self.last is None)
        self.last = (part.q[-1], part.q_target[-1])

    def end(self, traj: Trajectory) -> None:
        """What needs the whole run: a tracking run's reference tip path, drawn once."""
        if self.scene is None or traj.tip_target is None:
            return
        ref = traj.tip_target[:: max(1, traj.n // REFERENCE_PATH_POINTS)]
        strip = np.column_stack([ref[:, 0], np.zeros(len(ref)), ref[:, 1]]).astype(np.float32)
        self.rec.log(
            f"{self.world}/{REFERENCE_PATH}",
            rr.LineStrips3D([strip], colors=[REFERENCE_PATH_COLOR], radii=[0.004]),
            static=True,
        )


def log_trajectory(
    rec: rr.RecordingStream,
    traj: Trajectory,
    *,
    prefix: str = "",
    model: mujoco.MjModel | ArmScene | None = None,
    label: str = "",
    color: Color | None = None,
    ideal: Array | None = None,
) -> None:
    """Log one run: the plots and, given a model, the moving arm, its target ghost and trail.

    Args:
        rec: where to log.
        traj: the run.
        prefix: entity path under which the run goes, e.g. ``"runs/w0-8"``; empty for one run.
        model: the plant (or its :class:`ArmScene`) to draw; None logs the plots only.
        label: prefix of the legend labels (a run's name in a comparison).
        color: one colour for the run's series and arm; None keeps the joint and MJCF colours.
        ideal: the ideal linear loop's angles [rad], (n, 2), or None (see :func:`plot_series`).
    """
    scene = (
        None
        if model is None
        else model
        if isinstance(model, ArmScene)
        else ArmScene.from_model(model)
    )
    log = RunLog(rec, prefix=prefix, scene=scene, label=label, color=color)
    log.begin(traj, ideal)
    log.rows(traj, ideal)
    log.end(traj)


def markdown_table(title: str, values: Mapping[str, Any]) -> str:
    """A two-column markdown table of ``values``; nested mappings and lists become dotted keys."""
    rows = [f"## {title}", "", "| | |", "|---|---|"]
    for key, value in _flatten(values):
        rows.append(f"| {key} | {_shown(value)} |")
    return "\n".join(rows) + "\n"


def _shown(value: Any) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple)):
        return ", ".join(_shown(v) for v in value)
    return str(value)


def _flatten(values: Any, key: str = "") -> list[tuple[str, Any]]:
    if isinstance(values, Mapping):
        return [
            kv for k, v in values.items() for kv in _flatten(v, f"{key}.{k}" if key else str(k))
        ]
    nested = isinstance(values, (list, tuple)) and any(
        isinstance(v, (Mapping, list, tuple)) for v in values
    )
    if nested:
        return [kv for i, v in enumerate(values) for kv in _flatten(v, f"{key}[{i}]")]
    return [(key, values)]


def log_text(
    rec: rr.RecordingStream,
    *,
    prefix: str = "",
    parameters: Mapping[str, Any] | None = None,
    metrics: RunMetrics | Mapping[str, Any] | None = None,
) -> None:
    """Log a run's parameters and metrics as one markdown document (static) at ``info``.

    :class:`RunMetrics` become a table with a column per joint and one for the units
    (:func:`~twolink_mj.viz.metrics_table.metrics_markdown`); a mapping, and the parameters,
    a two-column table of their keys.
    """
    parts = [
        metrics_markdown(values)
        if isinstance(values, RunMetrics)
        else markdown_table(title, values)
        for title, values in (("Metrics", metrics), ("Parameters", parameters))
        if values is not None
    ]
    if parts:
        rec.log(
            _join(prefix, INFO),
            rr.TextDocument("\n".join(parts), media_type=rr.MediaType.MARKDOWN),
            static=True,
        )


def _scene(model: mujoco.MjModel | None) -> ArmScene:
    return ArmScene.from_model(load_model() if model is None else model)


@dataclasses.dataclass(frozen=True)
class RunContent:
    """What the recording of one run shows.

    Attributes:
        traj: the run.
        scene: the plant's bodies and geoms, drawn in 3D.
        parameters: the run's parameters, shown as a table (e.g. ``RunConfig.as_dict()``).
        metrics: the run's metrics, shown as a table.
        ideal: the ideal linear loop's angles [rad], (n, 2), plotted beside θ, or None.
    """

    traj: Trajectory
    scene: ArmScene
    parameters: Mapping[str, Any] | None = None
    metrics: RunMetrics | Mapping[str, Any] | None = None
    ideal: Array | None = None

    @classmethod
    def of(
        cls,
        traj: Trajectory,
        *,
        model: mujoco.MjModel | None = None,
        parameters: Mapping[str, Any] | None = None,
        metrics: RunMetrics | Mapping[str, Any] | None = None,
        ideal: Array | None = None,
    ) -> RunContent:
        """The content of a run on ``model`` (None: ``models/twolink.xml``)."""
        return cls(traj, _scene(model), parameters, metrics, ideal)

    def blueprint(self) -> rrb.Blueprint:
        """The default layout for this run."""
        return recording_blueprint(scene=self.scene)

    def log(self, rec: rr.RecordingStream) -> None:
        """Log everything into ``rec``: the world axes, the arm, the plots and the text."""
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        log_trajectory(rec, self.traj, model=self.scene, ideal=self.ideal)
        log_text(rec, parameters=self.parameters, metrics=self.metrics)


def new_stream() -> rr.RecordingStream:
    """A recording stream of its own: rerun's default id is shared by the whole process."""
    return rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())


FLUSH_TIMEOUT = 60.0
"""How long rerun may take to encode a recording [s] before the write is reported as failed."""


REFERENCE_PATH = "reference_path"
"""Entity of a tracking run's reference tip path under ``world/``."""
REFERENCE_PATH_POINTS = 2000
REFERENCE_PATH_COLOR = (40, 170, 90, 255)


def _write(path: Path, blueprint: rrb.Blueprint, log: Callable[[rr.RecordingStream], None]) -> Path:
    # rerun's file sink writes from its own thread; on a full disk that thread fails and a plain
    # flush() waits for it for ever, in native code that ignores Ctrl-C. So the recording is
    # encoded into memory (which cannot fail that way) under a timeout, and this process writes
    # the bytes itself: a full disk is then an ordinary OSError, reported and cleaned up.
    rec = new_stream()
    stream = rr.binary_stream(rec)
    try:
        rec.send_blueprint(blueprint, make_active=False, make_default=True)
        log(rec)
        try:
            data = stream.read(flush=True, flush_timeout_sec=FLUSH_TIMEOUT)
        except RuntimeError as exc:
            raise WriteFailed(f"rerun could not encode {path.name}: {exc}") from exc
    finally:
        rec.disconnect()
    payload = data or b""

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())

    return atomic_write(path, write)


def write_recording(
    path: str | Path,
    traj: Trajectory,
    *,
    model: mujoco.MjModel | None = None,
    parameters: Mapping[str, Any] | None = None,
    metrics: RunMetrics | Mapping[str, Any] | None = None,
    ideal: Array | None = None,
) -> Path:
    """Write one run to an ``.rrd`` that opens in ``rerun FILE`` ready to read, atomically.

    Args:
        path: the ``.rrd`` to write; replaced only once the new file is complete.
        traj: the run.
        model: the plant the run used, drawn in 3D; None draws ``models/twolink.xml``.
        parameters: the run's parameters, shown as a table (e.g. ``RunConfig.as_dict()``).
        metrics: the run's metrics, shown as a table.
        ideal: the ideal linear loop's angles [rad], (n, 2), plotted beside θ, or None.

    Returns:
        ``path``.
    """
    content = RunContent.of(traj, model=model, parameters=parameters, metrics=metrics, ideal=ideal)
    return _write(Path(path), content.blueprint(), content.log)

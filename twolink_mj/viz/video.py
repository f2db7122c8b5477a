"""Videos of saved runs: frames from the recorded trajectory, encoded to H.264 mp4 and GIF.

Frames come from the saved trajectory (qpos set from the recorded angles, then ``mj_forward``),
never from simulating again. Frame i shows simulated time ``start + i / fps``, taken from the
nearest recorded row, so a span of T seconds gives round(T x fps) frames. Files are encoded by
the ffmpeg that imageio-ffmpeg ships, written under a temporary name in the target folder and
renamed at the end: a failure never leaves a truncated file under the final name.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from fractions import Fraction
from pathlib import Path
from typing import IO, Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from twolink_mj.errors import ConfigError, WriteFailed
from twolink_mj.plant.mjcf import load_model
from twolink_mj.runs.folder import list_in_manifest, made_dirs, read_run
from twolink_mj.runs.staging import MANIFEST, output_lock, temporary_sibling
from twolink_mj.sim.trajectory import Trajectory
from twolink_mj.validate import non_negative, positive
from twolink_mj.viz.choices import MAX_FPS as MAX_FPS
from twolink_mj.viz.choices import VIDEO as VIDEO
from twolink_mj.viz.gl_backend import RenderError
from twolink_mj.viz.overlay_text import TextOverlay
from twolink_mj.viz.render_scene import (
    DEFAULT_QUALITY,
    MAX_SIZE,
    REFERENCE_RGBA,
    CameraSpec,
    ExtraGeom,
    OffscreenRenderer,
    behind_plane,
    ghost_geoms,
    make_camera,
    quality_preset,
    scenery_geoms,
    tip_positions,
)

_PIPE_MAX = 1 << 20  # /proc/sys/fs/pipe-max-size's default for an unprivileged process [B]
# What ffmpeg says when the file system, not the video, is at fault.
_IO_REASONS = ("No space left on device", "Disk quota exceeded", "Input/output error")
# How far the drawn trail may depart from the tip's recorded path [m]: about a fifth of a pixel
# at 640x480 from the front camera.
TRAIL_TOLERANCE = 0.002
# x264's fastest preset: a third less encoding time than veryfast and, at the same quality
# target, frames as close to the rendered ones (40.9 dB PSNR against 39.6 for the default 3 s
# run), in a larger file (190 kB against 75 kB). One encoder thread: a fifth less CPU than
# x264's frame threads (0.21-0.23 s against 0.27-0.29 s for the default 3 s video, same file),
# and ultrafast on one core still outpaces the software renderer that feeds it.
_MP4_ARGS = (
    "-c:v", "libx264", "-preset", "ultrafast", "-crf", "20", "-threads", "1",
    "-pix_fmt", "yuv420p", "-movflags", "+faststart",
)  # fmt: skip
# One palette for the whole clip, built by ffmpeg from every frame.
_GIF_ARGS = (
    "-vf", "split[a][b];[a]palettegen=stats_mode=full[p];[b][p]paletteuse=dither=bayer",
    "-loop", "0",
)  # fmt: skip


@dataclasses.dataclass(frozen=True)
class VideoOptions:
    """What to render and how.

    Attributes:
        fps: frames per second of the video [1/s]; also the sampling of simulated time.
        width: requested frame width [px]; an odd value is rounded up for H.264.
        height: requested frame height [px]; likewise.
        start: first simulated instant shown [s]; None for the run's start.
        end: simulated instant where the video ends [s]; None for the run's end.
        camera: the camera (default: the MJCF's ``front`` camera, the paper's x-y view).
        quality: rendering preset name (see ``render_scene.QUALITY_PRESETS``).
        gif: also write a GIF next to the mp4.
        ghost: draw the target configuration as a translucent arm.
        trail: draw the tip's path since ``start``.
        text: draw time, angles, errors and torques (and the run's metrics) on the frames.
        path: the mp4 to write; None for ``video.mp4`` in the run folder.
    """

    fps: float = 30.0
    width: int = 640
    height: int = 480
    start: float | None = None
    end: float | None = None
    camera: CameraSpec = dataclasses.field(default_factory=CameraSpec)
    quality: str = DEFAULT_QUALITY
    gif: bool = False
    ghost: bool = True
    trail: bool = True
    text: bool = True
    path: Path | None = None

    def __post_init__(self) -> None:
        fps = positive("fps", self.fps)
        if fps > MAX_FPS:
            raise ConfigError(
                f"fps = {fps:g} is above {MAX_FPS:g}; give 1 to {MAX_FPS:g} frames per second"
            )
        object.__setattr__(self, "fps", fps)
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or not 16 <= value <= MAX_SIZE:
                raise ConfigError(
                    f"video {name} = {value!r} [px] must be a whole number in 16..{MAX_SIZE}"
                )
            object.__setattr__(self, name, int(value))
        if self.start is not None:
            object.__setattr__(self, "start", non_negative("video start", self.start))
        if self.end is not None:
            object.__setattr__(self, "end", positive("video end", self.end))
        if self.start is not None and self.end is not None and self.end <= self.start:
            raise ConfigError(f"video end = {self.end:g} s must be after start = {self.start:g} s")
        quality_preset(self.quality)
        if self.path is not None:
            path = Path(self.path)
            if path.suffix.lower() != ".mp4":
                raise ConfigError(f"video path {str(path)!r} must end in .mp4")
            object.__setattr__(self, "path", path)

    @property
    def size(self) -> tuple[int, int]:
        """The frame size written, (width, height) [px]: H.264 with 4:2:0 needs both even."""
        return self.width + self.width % 2, self.height + self.height % 2

    @property
    def evened(self) -> bool:
        """True if :attr:`size` differs from the requested size."""
        return self.size != (self.width, self.height)


@dataclasses.dataclass(frozen=True)
class VideoResult:
    """What :func:`render_run` wrote.

    Attributes:
        video: the mp4.
        gif: the GIF, or None.
        frames: number of frames.
        size: frame size (width, height) [px].
        fps: frames per second [1/s].
        start: simulated time of the first frame [s].
        wall_time: time taken to render and encode [s].
    """

    video: Path
    gif: Path | None
    frames: int
    size: tuple[int, int]
    fps: float
    start: float
    wall_time: float

    @property
    def paths(self) -> list[Path]:
        """The files written."""
        return [self.video] + ([self.gif] if self.gif is not None else [])


def frame_rows(
    traj: Trajectory, options: VideoOptions
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Simulated time of each frame and the trajectory row it shows.

    Returns:
        ``(times [s], rows)``, both (n_frames,).

    Raises:
        ConfigError: if the span is outside the run or shorter than one frame.
    """
    if traj.n < 2:
        raise ConfigError(f"the run has {traj.n} rows; a video needs at least 2")
    if not np.isfinite(traj.q).any(axis=1).any() or not np.isfinite(traj.t).all():
        raise ConfigError("the run has no finite joint angles to draw; nothing to render")
    t0, t_end = float(traj.t[0]), float(traj.t[-1])
    dt = float(traj.timestep)
    start = t0 if options.start is None else options.start
    end = t_end if options.end is None else options.end
    if not t0 <= start < t_end or end > t_end + 0.5 * dt:
        raise ConfigError(
            f"video span {start:g}..{end:g} s is outside the run, which covers {t0:g}..{t_end:g} s"
        )
    if end <= start:
        raise ConfigError(f"video end = {end:g} s must be after start = {start:g} s")
    n_frames = round((end - start) * options.fps)
    if n_frames < 1:
        raise ConfigError(
            f"video span {end - start:g} s at {options.fps:g} fps is shorter than one frame"
        )
    times = start + np.arange(n_frames) / options.fps
    rows = np.clip(np.rint((times - t0) / dt).astype(np.int64), 0, traj.n - 1)
    return times, rows


def check_before_run(options: VideoOptions, model: mujoco.MjModel, *, duration: float) -> None:
    """Refuse a camera the model lacks or a span past a run of ``duration``, before it runs.

    Args:
        options: the video asked for.
        model: the plant the run will use.
        duration: the run's simulated time [s] (rounded to whole timesteps, as the run is).

    Raises:
        ConfigError: naming the camera or the span, and what would be valid.
    """
    make_camera(model, options.camera)
    dt = float(model.opt.timestep)
    t_end = max(1, round(duration / dt)) * dt
    start = 0.0 if options.start is None else options.start
    end = t_end if options.end is None else options.end
    if start >= t_end or end > t_end + 0.5 * dt:
        raise ConfigError(
            f"video span {start:g}..{end:g} s is outside the run, which will cover "
            f"0..{t_end:g} s; give start= and end= within it",
            param="start" if start >= t_end else "end",
        )


def trail_rows(
    points: NDArray[np.float64], *, tolerance: float = TRAIL_TOLERANCE
) -> NDArray[np.int64]:
    """Rows of a polyline that keep its shape within ``tolerance`` (Ramer-Douglas-Peucker).

    Every dropped point lies within ``tolerance`` of the segment between the kept points around
    it, so the trail costs a few dozen geoms per frame instead of one per recorded step.

    Args:
        points: positions [m], (n, 3).
        tolerance: largest distance of a dropped point from the kept polyline [m].

    Returns:
        Increasing row indices, the first and last row included, (m,).
    """
    n = len(points)
    keep = np.zeros(n, dtype=bool)
    keep[[0, -1]] = True
    spans = [(0, n - 1)]
    while spans:
        i, j = spans.pop()
        if j <= i + 1:
            continue
        a, ab = points[i], points[j] - points[i]
        rel = points[i + 1 : j] - a
        length2 = float(ab @ ab)
        s = np.clip(rel @ ab / length2, 0.0, 1.0) if length2 > 0 else np.zeros(len(rel))
        dist = np.linalg.norm(rel - s[:, None] * ab, axis=1)
        k = int(np.argmax(dist))
        if dist[k] > tolerance:
            spans += [(i, i + 1 + k), (i + 1 + k, j)]
            keep[i + 1 + k] = True
    return np.flatnonzero(keep)


def _pair(values: NDArray[np.float64], fmt: str) -> str:
    return ", ".join(format(float(v), fmt) for v in values)


def frame_text(traj: Trajectory, row: int, time_s: float) -> TextOverlay:
    """Time, angles, tracking errors and torques at one row."""
    return TextOverlay(
        "t [s]\ntheta [rad]\ntheta_d - theta\ntau [N m]",
        f"{time_s:.3f}\n{_pair(traj.q[row], '+.3f')}\n"
        f"{_pair(traj.q_target[row] - traj.q[row], '+.3f')}\n{_pair(traj.tau[row], '+.1f')}",
    )


def metrics_text(metrics: Mapping[str, Any]) -> TextOverlay | None:
    """Settling times and overshoots from a run's ``metrics.json``; None if they are missing."""
    try:
        joints = [metrics["joint1"], metrics["joint2"]]
        moving = metrics.get("reference") == "moving"
        settle = ", ".join(
            "n/a" if moving else "-" if j["settling_time"] is None else f"{j['settling_time']:.3f}"
            for j in joints
        )
        over = ", ".join(
            "n/a" if moving or j["overshoot_pct"] is None else f"{j['overshoot_pct']:.2f}"
            for j in joints
        )
        offset = ", ".join("-" if j.get("offset") is None else f"{j['offset']:.3g}" for j in joints)
        band = f"{100 * joints[0]['band']:g} % {joints[0]['band_reference']}"
    except (KeyError, TypeError, ValueError):
        return None
    return TextOverlay(
        f"settling [s] ({band})\noffset [rad]\novershoot [%]",
        f"{settle}\n{offset}\n{over}",
        int(mujoco.mjtGridPos.mjGRID_BOTTOMLEFT),
    )


def iter_frames(
    model: mujoco.MjModel,
    traj: Trajectory,
    options: VideoOptions,
    *,
    metrics: Mapping[str, Any] | None = None,
) -> Iterator[NDArray[np.uint8]]:
    """Render the frames of a run, each (height, width, 3) uint8 at ``options.size``.

    Args:
        model: the arm the run was recorded on.
        traj: the recorded run.
        options: what to draw.
        metrics: the run's ``metrics.json`` content, shown when ``options.text``.

    Raises:
        ConfigError: for a span outside the run or an unknown camera.
        RenderError: if no GL context can be created.
    """
    times, rows = frame_rows(traj, options)
    fixed: list[ExtraGeom] = scenery_geoms(model)
    ghost_cache: dict[tuple[float, float], list[ExtraGeom]] = {}
    tip = trail = None
    if options.trail:
        first = int(rows[0])
        tip = tip_positions(model, traj.q)
        trail = first + trail_rows(tip[first:])
    paths = []
    if options.trail and traj.tip_target is not None:
        # The reference's whole tip path, beside the trail the tip leaves (as the recording).
        ref = behind_plane(model, traj.tip_target)
        paths.append((ref[trail_rows(ref)], REFERENCE_RGBA))
    static_text = metrics_text(metrics) if options.text and metrics else None
    width, height = options.size
    data = mujoco.MjData(model)
    with OffscreenRenderer(
        model,
        width,
        height,
        quality=quality_preset(options.quality),
        camera=options.camera,
        max_extra_geoms=len(fixed)
        + 2 * model.ngeom
        + (0 if trail is None else len(trail) + 1)
        + sum(len(p) for p, _ in paths),
    ) as renderer:
        for time_s, row in zip(times.tolist(), rows.tolist(), strict=True):
            data.qpos[:] = traj.q[row]
            data.qvel[:] = traj.qdot[row]
            mujoco.mj_forward(model, data)
            geoms = fixed
            if options.ghost:
                target = (float(traj.q_target[row, 0]), float(traj.q_target[row, 1]))
                if target not in ghost_cache and all(math.isfinite(v) for v in target):
                    ghost_cache[target] = ghost_geoms(model, target)
                geoms = fixed + ghost_cache.get(target, [])
            points = None
            if tip is not None and trail is not None:
                # The trail ends exactly at the tip, inside the tip's sphere.
                points = np.vstack([tip[trail[trail <= row]], tip[row]])
            text: list[TextOverlay] = []
            if options.text:
                text.append(frame_text(traj, row, time_s))
                if static_text is not None:
                    text.append(static_text)
            yield renderer.render(data, geoms=geoms, trail=points, paths=paths, text=text)


class _FfmpegPipe:
    """One ffmpeg process reading raw RGB frames on stdin and writing ``path``."""

    def __init__(
        self,
        path: Path,
        size: tuple[int, int],
        fps: float,
        output_args: Sequence[str],
        *,
        name: str | None = None,
    ):
        self.path = path
        self.name = name or path.name
        self._log: IO[bytes] = tempfile.TemporaryFile()
        import imageio_ffmpeg  # where the video is made: `simulate` without --video needs none

        rate = Fraction(fps).limit_denominator(1001)
        cmd = [
            imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-loglevel", "error",
            "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{size[0]}x{size[1]}", "-r", str(rate),
            "-i", "-", "-an", *output_args, str(path),
        ]  # fmt: skip
        self._proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=self._log
        )
        if sys.platform == "linux":
            import fcntl  # not on Windows

            # Room for a whole frame in the pipe (64 KiB by default): a write returns at once,
            # and the next frame renders while ffmpeg reads and encodes this one.
            assert self._proc.stdin is not None
            with contextlib.suppress(OSError):
                frame = 3 * size[0] * size[1]
                fcntl.fcntl(self._proc.stdin, fcntl.F_SETPIPE_SZ, min(_PIPE_MAX, frame))

    def _error(self, what: str, message: str) -> Exception:
        """A full disk or an I/O error as :class:`WriteFailed`; anything else a RenderError."""
        for reason in _IO_REASONS:
            if reason.lower() in message.lower():
                return WriteFailed(f"{reason} (writing {self.name})")
        return RenderError(f"ffmpeg {what} {self.name}: {message}")

    def write(self, frame: NDArray[np.uint8]) -> None:
        assert self._proc.stdin is not None
        try:
            self._proc.stdin.write(np.ascontiguousarray(frame).data)
        except (BrokenPipeError, OSError) as exc:
            raise self._error("stopped while writing", self._close(kill=False)) from exc

    def finish(self) -> None:
        """Flush and wait for ffmpeg; raise if it failed."""
        message = self._close(kill=False)
        if message:
            raise self._error("could not write", message)

    def abort(self) -> None:
        """Stop ffmpeg without waiting for the file to be finished."""
        self._close(kill=True)

    def _close(self, *, kill: bool) -> str:
        """Close stdin, end the process; returns ffmpeg's complaint ('' if it succeeded)."""
        proc = self._proc
        if proc.returncode is None:
            if kill:
                proc.kill()
            with contextlib.suppress(OSError):
                assert proc.stdin is not None
                proc.stdin.close()
            proc.wait()
        if self._log.closed:
            return ""
        self._log.seek(0)
        text = self._log.read().decode(errors="replace").strip()
        self._log.close()
        if proc.returncode == 0:
            return ""
        return text or f"exit status {proc.returncode}"


def encode(
    frames: Iterable[NDArray[np.uint8]],
    path: Path,
    *,
    size: tuple[int, int],
    fps: float,
    gif_path: Path | None = None,
    total: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> int:
    """Encode frames to an H.264 mp4 (and a GIF), each renamed into place only when complete.

    Args:
        frames: (height, width, 3) uint8 arrays at ``size``.
        path: the mp4 to write.
        size: (width, height) [px], both even.
        fps: frames per second [1/s].
        gif_path: a GIF to write from the same frames, or None.
        total: number of frames expected, for ``progress``.
        progress: called with (frames done, ``total``) about every 10 % and at the end.

    Returns:
        The number of frames written.

    Raises:
        RenderError: if ffmpeg fails; no file is left under ``path`` or ``gif_path``, and
            files already there are kept.
    """
    if size[0] % 2 or size[1] % 2:
        raise ConfigError(f"H.264 needs an even frame size; got {size[0]}x{size[1]}")
    targets = [(path, _MP4_ARGS)] + ([(gif_path, _GIF_ARGS)] if gif_path is not None else [])
    pipes: list[_FfmpegPipe] = []
    count = 0
    done = False
    report_every = max(1, (total or 0) // 10)
    try:
        for final, args in targets:
            pipes.append(_FfmpegPipe(temporary_sibling(final), size, fps, args, name=final.name))
        for frame in frames:
            if frame.shape != (size[1], size[0], 3):
                raise ConfigError(
                    f"frame {count} has shape {frame.shape}; expected {(size[1], size[0], 3)}"
                )
            for pipe in pipes:
                pipe.write(frame)
            count += 1
            if progress is not None and total and (count % report_every == 0 or count == total):
                progress(count, total)
        if count == 0:
            raise ConfigError("no frames to encode")
        for pipe in pipes:
            pipe.finish()
        for pipe, (final, _) in zip(pipes, targets, strict=True):
            try:
                os.replace(pipe.path, final)
            except OSError as exc:
                raise WriteFailed(f"{exc.strerror or exc} (writing {final.name})") from exc
        done = True
    finally:
        close = getattr(frames, "close", None)
        if close is not None:
            close()  # frees the renderer's GL context now, not at garbage collection
        if not done:
            for pipe in pipes:
                pipe.abort()
                with contextlib.suppress(OSError):
                    pipe.path.unlink()
    return count


def load_run(run_dir: str | Path) -> tuple[mujoco.MjModel, Trajectory, dict[str, Any] | None]:
    """The plant model, trajectory and metrics (None if absent) of a run folder.

    Raises:
        ConfigError: if the folder has no manifest or trajectory.
        ModelError: if the run's MJCF cannot be loaded.
    """
    saved = read_run(run_dir)
    return load_model(saved.model_path), saved.trajectory, saved.metrics


def render_run(
    run_dir: str | Path,
    options: VideoOptions | None = None,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> VideoResult:
    """Render a saved run folder to ``video.mp4`` (and ``video.gif``).

    Args:
        run_dir: a folder written by ``twolink simulate --out``.
        options: what to render; defaults to :class:`VideoOptions` ().
        progress: called with (frames done, frames in all) about every 10 % and at the end.

    A video written into ``run_dir`` is added to the files its manifest lists, so that a rerun
    into the folder replaces it with the rest of the run. A folder made for ``options.path`` is
    removed again if the render fails before writing.

    Raises:
        ConfigError: for a bad folder or options.
        RenderError: if no GL backend works or ffmpeg fails.
    """
    start_clock = time.perf_counter()
    options = options if options is not None else VideoOptions()
    run_dir = Path(run_dir)
    model, traj, metrics = load_run(run_dir)
    times, _ = frame_rows(traj, options)
    path = options.path if options.path is not None else run_dir / VIDEO
    gif_path = path.with_suffix(".gif") if options.gif else None
    with made_dirs(path.parent, flag="video_output") as folder, output_lock(folder):
        count = encode(
            iter_frames(model, traj, options, metrics=metrics),
            path,
            size=options.size,
            fps=options.fps,
            gif_path=gif_path,
            total=len(times),
            progress=progress,
        )
        if folder.resolve() == run_dir.resolve() and (run_dir / MANIFEST).is_file():
            # Listed, so that a rerun into the folder replaces the video with the rest.
            list_in_manifest(run_dir, [p for p in (path, gif_path) if p is not None])
    return VideoResult(
        video=path,
        gif=gif_path,
        frames=count,
        size=options.size,
        fps=options.fps,
        start=float(times[0]),
        wall_time=time.perf_counter() - start_clock,
    )

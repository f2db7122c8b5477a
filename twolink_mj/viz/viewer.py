"""MuJoCo's own interactive viewer on a run: a saved one replayed, or one shown as it runs.

The viewer is MuJoCo's passive viewer (``mujoco.viewer.launch_passive``) on its own MjData:
this module sets the arm's state from the trajectory (or copies it from the running
simulation) and adds, in the viewer's ``user_scn``, what the video draws: the backdrop, floor,
grid and scale mark, the target ghost, the tip's trail and a tracking run's reference path
(:mod:`twolink_mj.viz.render_scene`). The view opens on the MJCF's ``front`` camera, the
video's; Esc frees the camera as in MuJoCo's viewer.

:class:`Playback` is the replay's clock and keys, free of any window, so that it can be tested
without a display. ``mujoco.viewer`` ends the whole process when there is no display, so
:func:`check_display` refuses before anything runs.
"""

from __future__ import annotations

import dataclasses
import math
import os
import queue
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from twolink_mj.errors import ConfigError
from twolink_mj.sim.trajectory import Trajectory
from twolink_mj.validate import positive
from twolink_mj.viz.choices import SPEEDS as SPEEDS
from twolink_mj.viz.gl_backend import has_display
from twolink_mj.viz.render_scene import (
    REFERENCE_RGBA,
    TRAIL_RGBA,
    CameraSpec,
    ExtraGeom,
    add_geoms,
    add_polyline,
    behind_plane,
    ghost_geoms,
    make_camera,
    scenery_geoms,
    tip_positions,
)

Array = NDArray[np.float64]

# GLFW key codes, as ``key_callback`` receives them.
KEY_SPACE, KEY_MINUS, KEY_EQUAL, KEY_R = 32, 45, 61, 82
KEY_BACKSPACE, KEY_RIGHT, KEY_LEFT = 259, 262, 263
KEY_KP_SUBTRACT, KEY_KP_ADD = 333, 334
STEP_S = 1 / 30  # simulated time one arrow key moves a paused replay [s]: a video frame
FRAME_S = 1 / 60  # wall time between the viewer's updates [s]
CLOSE_S = 0.5  # longest wait for the viewer's thread to end after closing its window [s]
_UNFINISHED: list[threading.Thread] = []  # viewer threads still running after their close()
TRAIL_WIDTH = 3.0  # [px]
KEYS_HELP = (
    "space\nright / left\n+ / -\nbackspace, R\nEsc",
    "play / pause\nstep (paused)\nspeed\nrestart\nfree camera",
)
NO_DISPLAY = (
    "MuJoCo's viewer needs a display, and there is none (DISPLAY and WAYLAND_DISPLAY are "
    "unset); run it under `xvfb-run`, or on a machine with a display; `twolink render` makes "
    "a video headlessly"
)


def check_display(environ: Mapping[str, str] | None = None) -> None:
    """Refuse to open the viewer without a display, before anything runs.

    Raises:
        ConfigError: naming the fix, when neither DISPLAY nor WAYLAND_DISPLAY is set.
    """
    if not has_display(dict(os.environ if environ is None else environ)):
        raise ConfigError(NO_DISPLAY)


@dataclasses.dataclass
class Playback:
    """The replay's clock: which instant of the run is shown, and what the keys do to it.

    Attributes:
        t0: the run's first instant [s].
        t_end: its last instant [s].
        time: the instant shown [s].
        playing: True while time runs; a replay pauses by itself at the end.
        speed: simulated seconds per wall-clock second, one of ``SPEEDS``.
    """

    t0: float
    t_end: float
    time: float = math.nan
    playing: bool = True
    speed: float = 1.0

    def __post_init__(self) -> None:
        if not self.t_end > self.t0:
            raise ConfigError(f"the run covers {self.t0:g}..{self.t_end:g} s; nothing to replay")
        if math.isnan(self.time):
            self.time = self.t0
        if not self.t0 <= self.time <= self.t_end:
            raise ConfigError(
                f"start = {self.time:g} s is outside the run, which covers "
                f"{self.t0:g}..{self.t_end:g} s"
            )
        if self.speed not in SPEEDS:
            raise ConfigError(
                f"speed = {self.speed:g}; valid: {', '.join(f'{s:g}' for s in SPEEDS)}"
            )

    def key(self, key: int) -> None:
        """Act on one GLFW key code (see ``KEYS_HELP``); other keys are ignored."""
        if key == KEY_SPACE:
            if not self.playing and self.time >= self.t_end:
                self.time = self.t0  # play again from the start
            self.playing = not self.playing
        elif key in (KEY_RIGHT, KEY_LEFT) and not self.playing:
            step = STEP_S if key == KEY_RIGHT else -STEP_S
            self.time = min(self.t_end, max(self.t0, self.time + step))
        elif key in (KEY_EQUAL, KEY_KP_ADD, KEY_MINUS, KEY_KP_SUBTRACT):
            i = SPEEDS.index(self.speed) + (1 if key in (KEY_EQUAL, KEY_KP_ADD) else -1)
            self.speed = SPEEDS[min(len(SPEEDS) - 1, max(0, i))]
        elif key in (KEY_BACKSPACE, KEY_R):
            self.time = self.t0
            self.playing = True

    def advance(self, wall: float) -> None:
        """Let ``wall`` seconds of wall-clock time pass; stops at the end of the run."""
        if self.playing:
            self.time = min(self.t_end, self.time + self.speed * wall)
            if self.time >= self.t_end:
                self.playing = False

    def row(self, timestep: float) -> int:
        """The trajectory row nearest the instant shown, for rows every ``timestep`` [s]."""
        return round((self.time - self.t0) / timestep)

    def status(self) -> str:
        """What the overlay says about the clock."""
        state = "playing" if self.playing else "paused"
        return f"{state}, speed x{self.speed:g}"


class _Window:
    """One passive viewer window on ``model``, decorated as the video, from the front camera."""

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        camera: CameraSpec | None,
        key_callback: Callable[[int], None] | None = None,
    ) -> None:
        import mujoco.viewer  # here: importing it starts nothing, but it needs GLFW

        self.model = model
        self.data = mujoco.MjData(model)
        self.scenery = scenery_geoms(model)
        self._ghosts: dict[tuple[float, float], list[ExtraGeom]] = {}
        cam = make_camera(model, camera if camera is not None else CameraSpec())
        before = set(threading.enumerate())
        self._threads: list[threading.Thread] = []
        self.handle: Any = None
        try:
            self.handle = mujoco.viewer.launch_passive(
                model, self.data, key_callback=key_callback, show_left_ui=False,
                show_right_ui=False,
            )  # fmt: skip
        except BaseException:  # an interrupt while the window opens: no handle to close it
            _UNFINISHED.extend(t for t in threading.enumerate() if t not in before)
            raise
        # launch_passive renders in a daemon thread that it keeps to itself; close() waits for
        # it: a process that exits while it draws gets GLX errors or a segfault.
        self._threads = [t for t in threading.enumerate() if t not in before]
        try:
            self._aim(cam)
        except BaseException:
            self.close()
            raise

    def _aim(self, cam: mujoco.MjvCamera) -> None:
        with self.handle.lock():
            self.handle.cam.type = cam.type
            self.handle.cam.fixedcamid = cam.fixedcamid
            if cam.type == mujoco.mjtCamera.mjCAMERA_FREE:
                self.handle.cam.lookat[:] = cam.lookat
                self.handle.cam.distance = cam.distance
                self.handle.cam.azimuth = cam.azimuth
                self.handle.cam.elevation = cam.elevation

    def running(self) -> bool:
        return self.handle.is_running()

    def show(
        self,
        q: Sequence[float],
        qdot: Sequence[float],
        *,
        target: Sequence[float] | None,
        trail: Array | None,
        reference: Array | None,
        texts: list[tuple[int, int, str, str]],
    ) -> None:
        """Show the arm at ``q`` [rad] with the ghost at ``target`` and the given lines."""
        self.data.qpos[:] = q
        self.data.qvel[:] = qdot
        mujoco.mj_forward(self.model, self.data)
        geoms = list(self.scenery)
        if target is not None and all(math.isfinite(v) for v in target):
            key = (float(target[0]), float(target[1]))
            if key not in self._ghosts:
                if len(self._ghosts) > 64:  # a moving target: a new pose every frame
                    self._ghosts.clear()
                self._ghosts[key] = ghost_geoms(self.model, key)
            geoms += self._ghosts[key]
        with self.handle.lock():
            scn = self.handle.user_scn
            scn.ngeom = 0
            add_geoms(scn, geoms)
            if reference is not None and len(reference) >= 2:
                add_polyline(scn, reference, width=2.5 * TRAIL_WIDTH, rgba=REFERENCE_RGBA)
            if trail is not None and len(trail) >= 2:
                add_polyline(scn, trail, width=TRAIL_WIDTH, rgba=TRAIL_RGBA)
        self.handle.set_texts(texts)
        self.handle.sync()

    def close(self, timeout: float = CLOSE_S) -> bool:
        """Close the window and wait up to ``timeout`` [s] for its thread to end.

        Returns:
            True if the viewer's thread ended in time.
        """
        self.handle.close()
        deadline = time.monotonic() + timeout
        for thread in self._threads:
            thread.join(max(0.0, deadline - time.monotonic()))
        _UNFINISHED.extend(t for t in self._threads if t.is_alive())
        return not any(t.is_alive() for t in self._threads)


def still_drawing() -> bool:
    """True while a closed window's thread has not ended (:meth:`_Window.close` timed out).

    A process must not then exit normally: Mesa's exit handlers wait for its render threads,
    which wait for the viewer's, and the process hangs. ``twolink`` then ends with ``os._exit``
    (:func:`twolink_mj.cli.main.main`).
    """
    return any(t.is_alive() for t in _UNFINISHED)


def _font() -> int:
    return int(mujoco.mjtFontScale.mjFONTSCALE_150)


def _state_text(
    t: float, q: Sequence[float], target: Sequence[float] | None, status: str
) -> tuple[int, int, str, str]:
    err = (
        "-"
        if target is None
        else ", ".join(f"{a - b:+.3f}" for a, b in zip(target, q, strict=True))
    )
    return (
        _font(),
        int(mujoco.mjtGridPos.mjGRID_TOPLEFT),
        "t [s]\ntheta [rad]\ntheta_d - theta\n",
        f"{t:.3f}\n{', '.join(f'{v:+.3f}' for v in q)}\n{err}\n{status}",
    )


def _keys_text() -> tuple[int, int, str, str]:
    return (_font(), int(mujoco.mjtGridPos.mjGRID_BOTTOMRIGHT), *KEYS_HELP)


def replay(
    model: mujoco.MjModel,
    traj: Trajectory,
    *,
    start: float | None = None,
    paused: bool = False,
    speed: float = 1.0,
    camera: CameraSpec | None = None,
    on_open: Callable[[], None] | None = None,
) -> None:
    """Replay a saved run in MuJoCo's viewer until its window is closed.

    Args:
        model: the plant the run was recorded on.
        traj: the run.
        start: the first instant shown [s]; None for the run's start.
        paused: open paused.
        speed: simulated seconds per wall-clock second, one of ``SPEEDS``.
        camera: the view; None for the MJCF's ``front`` camera.
        on_open: called once the first frame has been handed to the viewer.

    Raises:
        ConfigError: for no display, a run of fewer than 2 rows, or a start outside the run.
    """
    check_display()
    if traj.n < 2 or not np.isfinite(traj.q).all():
        raise ConfigError(f"the run has {traj.n} rows of finite angles; a replay needs 2 or more")
    clock = Playback(
        float(traj.t[0]),
        float(traj.t[-1]),
        time=math.nan if start is None else float(start),
        playing=not paused,
        speed=speed,
    )
    tip = tip_positions(model, traj.q)
    reference = None
    if traj.tip_target is not None:
        reference = behind_plane(model, traj.tip_target[:: max(1, traj.n // 2000)])
    keys: queue.SimpleQueue[int] = queue.SimpleQueue()  # from the viewer's thread
    window = _Window(model, camera=camera, key_callback=keys.put)
    opened = False
    try:
        last = time.perf_counter()
        while window.running():
            while not keys.empty():
                clock.key(keys.get())
            now = time.perf_counter()
            clock.advance(now - last)
            last = now
            row = min(traj.n - 1, clock.row(traj.timestep))
            shown_tip = tip[: row + 1]
            stride = max(1, len(shown_tip) // 1500)  # a 1500-segment trail at most
            trail = np.vstack([shown_tip[::stride], tip[row]])
            window.show(
                traj.q[row],
                traj.qdot[row],
                target=traj.q_target[row],
                trail=trail,
                reference=reference,
                texts=[
                    _state_text(clock.time, traj.q[row], traj.q_target[row], clock.status()),
                    _keys_text(),
                ],
            )
            if not opened:
                opened = True
                if on_open is not None:
                    on_open()
            time.sleep(max(0.0, FRAME_S - (time.perf_counter() - now)))
    finally:
        window.close()


class LiveView:
    """A viewer window that shows a running simulation, paced to real time.

    Pass :meth:`watch` as the ``watch`` callback of ``simulate``, every :attr:`every` steps.
    Each call sleeps until ``t / realtime`` wall seconds have passed since the first, then
    shows the state. Closing the window lets the run finish at full speed.

    Args:
        model: the plant being simulated.
        realtime: simulated seconds per wall-clock second, > 0.
        target_at: θd at time t [rad], (2,), for the ghost.
        reference: the reference's tip path (x, y) [m], (n, 2), or None for a set point.
        camera: the view; None for the MJCF's ``front`` camera.

    Raises:
        ConfigError: for no display or a bad ``realtime``.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        realtime: float = 1.0,
        target_at: Callable[[float], Sequence[float]],
        reference: Array | None = None,
        camera: CameraSpec | None = None,
    ) -> None:
        check_display()
        self.realtime = positive("realtime", realtime)
        self.model = model
        self.every = max(1, round(FRAME_S * self.realtime / float(model.opt.timestep)))
        self._target_at = target_at
        self._reference = None if reference is None else behind_plane(model, np.asarray(reference))
        self._tip_body = int(model.jnt_bodyid[-1])
        self._trail: list[Array] = []
        self._window = _Window(model, camera=camera)
        self._start: float | None = None

    def watch(self, t: float, data: mujoco.MjData) -> None:
        """Show the state in ``data`` at simulated time ``t`` [s], once real time has caught up."""
        if not self._window.running():
            return
        now = time.perf_counter()
        if self._start is None:
            self._start = now - t / self.realtime
        wait = self._start + t / self.realtime - now
        if wait > 0:
            time.sleep(wait)
        self._trail.append(data.xipos[self._tip_body].copy())
        if len(self._trail) > 3000:
            self._trail = self._trail[::2]
        if wait < -FRAME_S:
            return  # behind real time (a slow renderer): drop this frame, keep the pace
        target = self._target_at(t)
        q = data.qpos.tolist()
        self._window.show(
            q,
            data.qvel.tolist(),
            target=target,
            trail=np.asarray(self._trail),
            reference=self._reference,
            texts=[_state_text(t, q, target, f"live, x{self.realtime:g} real time")],
        )

    def close(self) -> None:
        """Close the window."""
        self._window.close()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

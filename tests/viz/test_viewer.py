"""MuJoCo's viewer on a run: the replay's clock and keys, the refusals (no display, a bad run
folder) before anything runs, and, under Xvfb, a screenshot of the window whose tip pixels sit
where the front camera's pinhole projects the simulated tip; ``simulate --viewer`` paced to
real time and writing the same run as without it."""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import mujoco
import numpy as np
import pytest

from twolink_mj.cli.main import main
from twolink_mj.errors import ConfigError
from twolink_mj.runs.folder import load_trajectory
from twolink_mj.viz.video import load_run
from twolink_mj.viz.viewer import (
    KEY_BACKSPACE,
    KEY_EQUAL,
    KEY_LEFT,
    KEY_MINUS,
    KEY_R,
    KEY_RIGHT,
    KEY_SPACE,
    SPEEDS,
    STEP_S,
    Playback,
)

SHOT_T = 0.5  # [s]: mid-swing, the tip far from the ghost's


def test_playback_keys_pause_step_speed_and_restart():
    clock = Playback(0.0, 3.0)
    clock.advance(0.25)
    assert clock.time == pytest.approx(0.25) and clock.playing
    clock.key(KEY_RIGHT)  # steps only when paused
    assert clock.time == pytest.approx(0.25)
    clock.key(KEY_SPACE)
    clock.advance(1.0)
    assert clock.time == pytest.approx(0.25) and not clock.playing
    clock.key(KEY_RIGHT)
    clock.key(KEY_RIGHT)
    clock.key(KEY_LEFT)
    assert clock.time == pytest.approx(0.25 + STEP_S)
    for _ in range(20):
        clock.key(KEY_LEFT)
    assert clock.time == 0.0  # not before the run
    clock.key(KEY_EQUAL)
    assert clock.speed == 2.0
    for _ in range(10):
        clock.key(KEY_MINUS)
    assert clock.speed == SPEEDS[0]
    clock.key(KEY_EQUAL)
    clock.key(KEY_SPACE)
    clock.advance(8.0)  # 8 s at 1/8 speed: 1 s of the run
    assert clock.time == pytest.approx(1.0)
    clock.advance(100.0)
    assert clock.time == 3.0 and not clock.playing  # pauses at the end
    clock.key(KEY_SPACE)  # and plays again from the start
    assert clock.time == 0.0 and clock.playing
    clock.advance(1.0)
    for key in (KEY_BACKSPACE, KEY_R):
        clock.key(KEY_SPACE)
        clock.advance(0.5)
        clock.key(key)
        assert clock.time == 0.0 and clock.playing
    assert clock.row(0.001) == 0


@pytest.mark.parametrize(
    ("kwargs", "says"),
    [
        (dict(time=4.0), "outside the run, which covers 0..3 s"),
        (dict(speed=3.0), "valid: 0.0625, 0.125, 0.25, 0.5, 1, 2, 4, 8"),
    ],
)
def test_playback_refuses_a_start_outside_the_run_and_an_unknown_speed(kwargs, says):
    with pytest.raises(ConfigError, match=re.escape(says)):
        Playback(0.0, 3.0, **kwargs)


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("viewer") / "run"
    assert main(["simulate", "--out", str(out), "--duration", "1"]) == 0
    return out


def _env(**changes: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(changes, RERUN_ANALYTICS="0")
    return env


def _cli(args, env, cwd, timeout=120):
    return subprocess.run(
        [sys.executable, "-m", "twolink_mj", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=timeout,
    )


def test_no_display_is_refused_with_the_fix_before_anything_runs(saved_run, tmp_path):
    # Two fresh processes without DISPLAY: mujoco.viewer would end this one.
    for args in (["view", str(saved_run)], ["simulate", "--viewer", "--out", str(tmp_path / "r")]):
        proc = _cli(args, _env(), tmp_path)
        assert proc.returncode == 2, proc.stderr
        assert "xvfb-run" in proc.stderr and "twolink render" in proc.stderr
        assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert list(tmp_path.iterdir()) == []


def test_bad_run_dir_and_options_are_refused(saved_run, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("DISPLAY", ":12345")  # never opened: the refusals come first
    assert main(["view", str(tmp_path / "nothing")]) == 2
    assert "not a run folder" in capsys.readouterr().err
    assert main(["view", str(saved_run), "--start", "5"]) == 2
    assert "outside the run, which covers 0..1 s" in capsys.readouterr().err
    assert main(["view", str(saved_run), "--speed", "3"]) == 2
    assert "valid: 0.0625" in capsys.readouterr().err
    out = tmp_path / "r"
    assert main(["simulate", "--realtime", "2", "--out", str(out)]) == 2
    assert "give --viewer too" in capsys.readouterr().err
    assert main(["simulate", "--viewer", "--realtime", "0", "--out", str(out)]) == 2
    assert "realtime" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


# --- under Xvfb ---


@pytest.fixture(scope="module")
def xvfb(require_system) -> Iterator[str]:
    """A virtual X display of 1280x720 (no window manager: a window opens at the top left)."""
    require_system("xvfb")
    read, write = os.pipe()
    proc = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write), "-screen", "0", "1280x720x24", "-nolisten", "tcp"],
        pass_fds=(write,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write)
    with os.fdopen(read) as f:
        number = f.readline().strip()  # Xvfb writes its display number once it is ready
    assert number.isdigit(), "Xvfb did not start"
    try:
        yield f":{number}"
    finally:
        proc.kill()
        proc.wait()


def _grab(display: str) -> np.ndarray:
    from PIL import ImageGrab

    return np.asarray(ImageGrab.grab(xdisplay=display).convert("RGB"))


def red(frame: np.ndarray) -> np.ndarray:
    """The tip sphere's pixels: material rgba 0.95 0.1 0.1, shaded."""
    r, g, b = (frame[..., i].astype(float) for i in range(3))
    return (r > 90) & (g < 0.35 * r) & (b < 0.35 * r)


def _wait_for_line(proc: subprocess.Popen, text: str, timeout: float) -> None:
    """Read proc's stdout until a line says ``text``; fail after ``timeout`` [s]."""
    found = threading.Event()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            if text in line:
                found.set()
                return

    threading.Thread(target=read, daemon=True).start()
    if not found.wait(timeout):
        proc.kill()
        _, err = proc.communicate()
        pytest.fail(f"no {text!r} from the viewer in {timeout:g} s: {err[-2000:]}")


def test_view_screenshot_has_the_tip_where_the_camera_projects_it(saved_run, xvfb, tmp_path):
    proc = subprocess.Popen(
        [sys.executable, "-m", "twolink_mj", "view", str(saved_run), "--start", str(SHOT_T)]
        + ["--paused"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(DISPLAY=xvfb),
        cwd=tmp_path,
    )
    try:
        _wait_for_line(proc, "viewer open", 60)
        # The first frame is handed over; wait until the screen holds it, unchanged.
        deadline, shot, previous = time.monotonic() + 30, None, None
        while time.monotonic() < deadline:
            shot = _grab(xvfb)
            if previous is not None and red(shot).sum() > 50 and np.array_equal(shot, previous):
                break
            previous = shot
        assert shot is not None
    finally:
        proc.kill()
        proc.communicate()
    # The window: the backdrop fills it, the root window around it is black.
    rows, cols = np.nonzero(shot.sum(axis=-1) > 0)
    top, left = rows.min(), cols.min()
    height, width = rows.max() + 1 - top, cols.max() + 1 - left
    assert (top, left) == (0, 0) and 400 <= height <= 720 and 400 <= width <= 1280
    window = shot[top : top + height, left : left + width]

    model, traj, _ = load_run(saved_run)
    data = mujoco.MjData(model)
    data.qpos[:] = traj.q[round(SHOT_T / traj.timestep)]
    mujoco.mj_forward(model, data)
    tip = data.geom_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "mass2")]
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "front")
    # A pinhole looking along the camera's -z, from its pose and fovy alone.
    x, y, z = data.cam_xmat[cam].reshape(3, 3).T @ (tip - data.cam_xpos[cam])
    focal = 0.5 * height / math.tan(math.radians(model.cam_fovy[cam]) / 2)
    u, v = width / 2 + focal * x / -z, height / 2 - focal * y / -z
    vs, us = np.nonzero(red(window))
    near = np.hypot(us + 0.5 - u, vs + 0.5 - v) < 30
    assert near.sum() > 60, (near.sum(), (u, v))  # a sphere of 0.08 m, about 7 px radius
    cu, cv = us[near].mean() + 0.5, vs[near].mean() + 0.5
    assert math.hypot(cu - u, cv - v) < 2.5, ((cu, cv), (u, v))
    assert near.sum() == red(window).sum()  # no other red: nothing drawn elsewhere


def test_simulate_viewer_paces_the_run_and_writes_the_same_run(xvfb, tmp_path):
    """Slow by nature: a process with a viewer window, paced to 1 s at twice real time."""
    live, plain = tmp_path / "live", tmp_path / "plain"
    args = ["simulate", "--duration", "1"]
    proc = _cli(
        [*args, "--viewer", "--realtime", "2", "--out", str(live)], _env(DISPLAY=xvfb), tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    assert main([*args, "--out", str(plain)]) == 0
    elapsed = float(re.search(r"simulated 1\.000 s \(\d+ rows\) in ([\d.]+) s", proc.stdout)[1])
    assert 0.5 <= elapsed < 5.0  # 1 s at twice real time; the plain run takes ~0.03 s
    a, b = load_trajectory(live / "trajectory.npz"), load_trajectory(plain / "trajectory.npz")
    for name in ("t", "q", "qdot", "tau"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert sorted(p.name for p in live.iterdir()) == sorted(p.name for p in plain.iterdir())


# --- signals, and an X server that goes away ---


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_view_closes_and_exits_within_a_second_of_a_signal(saved_run, xvfb, tmp_path, sig, code):
    proc = subprocess.Popen(
        [sys.executable, "-m", "twolink_mj", "view", str(saved_run)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(DISPLAY=xvfb),
        cwd=tmp_path,
    )
    _wait_for_line(proc, "viewer open", 60)
    sent = time.monotonic()
    proc.send_signal(sig)
    try:
        proc.wait(timeout=10)
    finally:
        proc.kill()
        _, err = proc.communicate()
    elapsed = time.monotonic() - sent
    assert proc.returncode == code, err
    assert elapsed < 1.0, elapsed  # it used to print a GLX error and hang for over 25 s
    assert err.strip().splitlines()[-1] == "twolink view: interrupted", err
    assert "Traceback" not in err and "X Error" not in err and "Exception ignored" not in err


def test_view_exits_when_its_x_server_goes_away(saved_run, require_system, tmp_path):
    require_system("xvfb")
    read, write = os.pipe()
    server = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write), "-screen", "0", "640x480x24", "-nolisten", "tcp"],
        pass_fds=(write,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write)
    with os.fdopen(read) as f:
        display = f":{f.readline().strip()}"
    proc = subprocess.Popen(
        [sys.executable, "-m", "twolink_mj", "view", str(saved_run)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(DISPLAY=display),
        cwd=tmp_path,
    )
    try:
        _wait_for_line(proc, "viewer open", 60)
    finally:
        server.kill()
        server.wait()
    try:
        proc.wait(timeout=10)  # Xlib ends the process on a lost connection
    finally:
        proc.kill()
        _, err = proc.communicate()
    assert proc.returncode == 1, err
    assert "Traceback" not in err, err

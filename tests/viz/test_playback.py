"""What a person sees: recordings played in rerun's headless native viewer.

The viewer renders with Mesa's software Vulkan driver (Debian ``mesa-vulkan-drivers``, which
``.ci/run`` installs) and is driven over its gRPC control API: open, seek, screenshot. The arm's
pixels are located by the MJCF's material colours and must sit where the trajectory puts the
elbow and tip, through one fitted camera scale and offset.
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import imageio.v3 as iio
import mujoco
import numpy as np
import pytest
import rerun_cli
from rerun.experimental import ViewerClient

from twolink_mj.cli.main import main
from twolink_mj.runs.config import RunConfig, execute
from twolink_mj.viz.recording import write_recording

RERUN = str(Path(rerun_cli.__file__).with_name("rerun"))
ENV = dict(os.environ, RERUN_ANALYTICS="0", RUST_LOG="error")
WINDOW = "1600x900"
SHOT_TIMES = (0.0, 0.35)  # [s]: the arm far from its target ghost, in two poses


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for(what: str, check, timeout: float = 60.0):
    deadline = time.monotonic() + timeout
    last: Exception | None = None
    while time.monotonic() < deadline:
        try:
            value = check()
            if value:
                return value
        except Exception as exc:  # the viewer is still starting  # noqa: BLE001
            last = exc
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}; last error: {last}")


@contextlib.contextmanager
def headless_viewer(*urls: str) -> Iterator[ViewerClient]:
    """A headless viewer of its own on a free port, opened on ``urls``; killed afterwards."""
    port = free_port()
    viewer = subprocess.Popen(
        [
            RERUN,
            "--headless",
            "--port",
            str(port),
            "--window-size",
            WINDOW,
            "--hide-welcome-screen",
            *urls,
        ],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    try:
        url = f"rerun+http://127.0.0.1:{port}/proxy"

        def connected() -> ViewerClient | None:
            assert viewer.poll() is None, "the viewer exited"
            client = ViewerClient.connect(url)
            return client if client.get_state() is not None else None

        yield wait_for("the viewer", connected)
    finally:
        viewer.terminate()
        try:
            viewer.wait(timeout=10)
        except subprocess.TimeoutExpired:
            viewer.kill()
            viewer.wait()
        assert viewer.stderr is not None
        viewer.stderr.close()


def loaded(client: ViewerClient, *, end_ns: int) -> bool:
    """True once a recording has arrived up to ``end_ns`` on sim_time and its views exist."""
    state = client.get_state()
    ends = [t.end for r in state.recordings for t in r.timelines if t.name == "sim_time"]
    return bool(state.views) and not state.loading and end_ns in ends


def view_id(client: ViewerClient, view_class: str) -> str:
    (view,) = [v for v in client.get_state().views if v.view_class == view_class]
    assert not view.reports, view.reports
    return view.view_id


def shot(client: ViewerClient, view: str, t: float) -> np.ndarray:
    ns = int(round(t * 1e9))
    client.set_time("sim_time", duration=np.timedelta64(ns, "ns"), play_state="paused")
    wait_for("the cursor", lambda: any(r.current_time == ns for r in client.get_state().recordings))
    # On a loaded machine the first frame after a seek may still show the last one: take frames
    # until two in a row agree.
    last = None
    for _ in range(8):
        image = iio.imread(io.BytesIO(client.take_screenshot(view)), extension=".png")[..., :3]
        if last is not None and np.array_equal(image, last):
            break
        last = image
        time.sleep(0.25)
    return image


def material_mask(image: np.ndarray, rgba) -> np.ndarray:
    """Pixels of a lit, opaque surface of this material: its hue, at least 35 % of its brightness.

    Shading scales a colour, so the direction of the RGB vector survives it; the pale translucent
    ghost and the white trail have other directions.
    """
    rgb = np.asarray(rgba[:3], dtype=float) * 255
    px = image.astype(float)
    norm = np.linalg.norm(px, axis=-1)
    cos = px @ rgb / (norm * np.linalg.norm(rgb) + 1e-9)
    return (cos > 0.99) & (norm > 0.35 * np.linalg.norm(rgb))


def centroid(mask: np.ndarray) -> np.ndarray:
    rows, cols = np.nonzero(mask)
    assert rows.size >= 12, f"only {rows.size} pixels found"
    return np.array([cols.mean(), rows.mean()])


def material_rgba(model: mujoco.MjModel, geom: str) -> np.ndarray:
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, geom)
    return model.mat_rgba[model.geom_matid[g]]


@pytest.fixture(autouse=True)
def _needs_vulkan(require_system) -> None:
    require_system("vulkan")


@pytest.fixture(scope="module")
def paper_run():
    return execute(RunConfig())


def test_screenshots_show_the_arm_where_the_trajectory_puts_it(tmp_path, paper_run):
    # Slow by nature: rerun's viewer is started headless and screenshots the recording through
    # Vulkan in software (lavapipe); the tip's pixels are then matched to the projected tip.
    traj, model = paper_run.trajectory, paper_run.model
    rrd = write_recording(
        tmp_path / "run.rrd",
        traj,
        model=model,
        parameters=paper_run.config.as_dict(),
        metrics=paper_run.metrics,
    )
    rows = [int(round(t / traj.timestep)) for t in SHOT_TIMES]
    # The chosen instants must be telling: the arm moved, and it is clear of the ghost.
    assert np.linalg.norm(traj.tip[rows[0]] - traj.tip[rows[1]]) > 0.5
    for r in rows:
        target_elbow = traj.elbow[-1]
        assert np.linalg.norm(traj.elbow[r] - target_elbow) > 0.5
    with headless_viewer(str(rrd)) as client:
        wait_for("the recording", lambda: loaded(client, end_ns=int(round(traj.t[-1] * 1e9))))
        classes = sorted(v.view_class for v in client.get_state().views)
        assert classes == sorted(["3D", "TextDocument"] + ["TimeSeries"] * 6)
        view = view_id(client, "3D")
        images = [shot(client, view, t) for t in SHOT_TIMES]
    background = np.median(images[0][:8, :8].reshape(-1, 3), axis=0)
    for image in images:
        drawn = np.abs(image.astype(int) - background).sum(axis=-1) > 60
        assert drawn.mean() > 0.002, "the 3D view is blank"
    changed = np.abs(images[0].astype(int) - images[1].astype(int)).sum(axis=-1) > 60
    assert changed.sum() > 200, "the two instants look the same"

    # Elbow and tip spheres in both shots: 8 pixel coordinates from 4 world points (x, z).
    found, world = [], []
    for image, r in zip(images, rows, strict=True):
        for geom, where in (("mass1", traj.elbow[r]), ("mass2", traj.tip[r])):
            found.append(centroid(material_mask(image, material_rgba(model, geom))))
            world.append(where)
    found, world = np.array(found), np.array(world)
    # The eye looks along +y with +z up, square to the arm's plane: a pinhole maps the plane
    # to the image by one scale s and an offset: u = cu + s x, v = cv - s z.
    a = np.zeros((8, 3))
    a[0::2, 0], a[0::2, 1] = world[:, 0], 1.0
    a[1::2, 0], a[1::2, 2] = -world[:, 1], 1.0
    (s, cu, cv), *_ = np.linalg.lstsq(a, found.reshape(-1), rcond=None)
    residual = np.abs(a @ np.array([s, cu, cv]) - found.reshape(-1)).max()
    assert residual < 3.0, f"sphere centres are {residual:.1f} px off the trajectory's"
    # The eye frames what the MJCF's front camera frames: the shoulder (world origin, on its
    # axis) in the middle, and the camera's fovy spanning the view's height at its distance.
    height, width = images[0].shape[:2]
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "front")
    depth = abs(model.cam_pos[cam][1])
    expected_scale = (height / 2) / (depth * np.tan(np.radians(model.cam_fovy[cam]) / 2))
    assert s == pytest.approx(expected_scale, rel=0.05)
    assert (cu, cv) == pytest.approx((width / 2, height / 2), abs=3.0)


def test_connect_streams_the_run_into_a_running_viewer(tmp_path):
    with headless_viewer() as client:
        out = tmp_path / "run"
        args = ["simulate", "--out", str(out), "--duration", "1", "--connect", "--url", client.url]
        assert main(args) == 0
        wait_for("the streamed run", lambda: loaded(client, end_ns=1_000_000_000))
        schema = client.get_recording_schema(paths_only=True)
        paths = {e.entity_path for e in schema.entities}
        assert {"/world/link1/link2", "/world/target/link1", "/plots/torque", "/info"} <= paths
        image = shot(client, view_id(client, "3D"), 0.5)
        assert (np.abs(image.astype(int) - image[0, 0]).sum(axis=-1) > 60).mean() > 0.002
    assert (out / "run.rrd").stat().st_size > 0  # the file is written too


def test_serve_hosts_the_run_for_viewers_until_ctrl_c(tmp_path):
    grpc_port, web_port = free_port(), free_port()
    server = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "twolink_mj",
            "simulate",
            "--out",
            str(tmp_path / "run"),
            "--duration",
            "1",
            "--serve",
            "--headless",
            "--grpc-port",
            str(grpc_port),
            "--web-port",
            str(web_port),
        ],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert server.stdout is not None
        seen = ""
        while "serving the recording" not in seen:
            line = server.stdout.readline()
            assert line, f"simulate --serve ended early: {server.communicate()[1]}"
            seen += line
        with urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read(4096).lower()
        with headless_viewer(f"rerun+http://127.0.0.1:{grpc_port}/proxy") as client:
            wait_for("the served run", lambda: loaded(client, end_ns=1_000_000_000))
    finally:
        server.send_signal(signal.SIGINT)
        _, err = server.communicate(timeout=30)
    assert server.returncode == 0 and "stopped serving" in err

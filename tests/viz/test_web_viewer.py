"""What a person sees in a browser: the web viewer that ``twolink simulate --serve`` hosts.

The page is opened in headless Chromium (Debian ``chromium``, which ``.ci/run`` installs),
rendering WebGL in software (SwiftShader), and driven over the DevTools protocol: a one-shot
``chromium --screenshot`` returns before the viewer's wasm has loaded, so screenshots are taken
over the protocol until the arm is drawn. The arm's pixels are found by the MJCF's material
colours, as in tests/viz/test_playback.py.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import imageio.v3 as iio
import mujoco
import numpy as np
import pytest
from websockets.sync.client import ClientConnection, connect

from twolink_mj.plant.mjcf import load_model
from twolink_mj.runs.folder import load_trajectory

ENV = dict(os.environ, RERUN_ANALYTICS="0", RUST_LOG="error")
WIDTH, HEIGHT = 960, 600  # [CSS px], the page's viewport (1280 x 800 took twice the CPU)
SHOT_TIMEOUT = 60.0  # [s] for the viewer to load and draw the arm
CHROMIUM_FLAGS = (
    "--headless=new",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--no-sandbox",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-extensions",
    "--remote-debugging-port=0",  # it writes the port it chose into DevToolsActivePort
    f"--window-size={WIDTH},{HEIGHT}",
)


@pytest.fixture(autouse=True)
def _needs_chromium(require_system) -> None:
    require_system("chromium")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def material_mask(image: np.ndarray, rgba) -> np.ndarray:
    """Pixels of a lit, opaque surface of this material (as tests/viz/test_playback.py)."""
    rgb = np.asarray(rgba[:3], dtype=float) * 255
    px = image.astype(float)
    norm = np.linalg.norm(px, axis=-1)
    cos = px @ rgb / (norm * np.linalg.norm(rgb) + 1e-9)
    return (cos > 0.99) & (norm > 0.35 * np.linalg.norm(rgb))


def material_rgba(model: mujoco.MjModel, geom: str) -> np.ndarray:
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, geom)
    return model.mat_rgba[model.geom_matid[g]]


class DevTools:
    """One page of a Chromium, over the browser's DevTools websocket (flat sessions)."""

    def __init__(self, ws: ClientConnection) -> None:
        self.ws = ws
        self.next_id = 0
        targets = self.call("Target.getTargets")["targetInfos"]
        (page,) = [t for t in targets if t["type"] == "page"]
        self.session = self.call("Target.attachToTarget", targetId=page["targetId"], flatten=True)[
            "sessionId"
        ]

    def call(self, method: str, *, page: bool = False, **params: Any) -> dict[str, Any]:
        """Send a command (to the page with ``page``) and return its result."""
        self.next_id += 1
        message: dict[str, Any] = {"id": self.next_id, "method": method, "params": params}
        if page:
            message["sessionId"] = self.session
        self.ws.send(json.dumps(message))
        while True:
            reply = json.loads(self.ws.recv(timeout=30))
            if reply.get("id") == self.next_id:
                assert "error" not in reply, reply["error"]
                return dict(reply["result"])

    def screenshot(self) -> np.ndarray:
        data = self.call("Page.captureScreenshot", page=True, format="png")["data"]
        return iio.imread(io.BytesIO(base64.b64decode(data)), extension=".png")[..., :3]


@contextlib.contextmanager
def devtools(profile: Path, deadline: float) -> Iterator[DevTools]:
    """The DevTools of the Chromium started with ``--user-data-dir=profile``, once it listens."""
    port_file = profile / "DevToolsActivePort"
    while not port_file.is_file() or len(port_file.read_text().split()) < 2:
        assert time.monotonic() < deadline, "Chromium did not open its DevTools port"
        time.sleep(0.1)
    port, path = port_file.read_text().split()[:2]
    with connect(f"ws://127.0.0.1:{port}{path}", max_size=2**27, open_timeout=10) as ws:
        yield DevTools(ws)


def arm_pixels(image: np.ndarray, model: mujoco.MjModel) -> dict[str, np.ndarray] | None:
    """The (x, y) pixels of the elbow, tip and link materials in the 3D view, or None.

    The blueprint puts the 3D view top left: the left two fifths of the width, the upper three
    fifths of the rest under the top bar. The plots' joint colours are close to the arm's, so
    only that part of the page is searched.
    """
    height, width = image.shape[:2]
    view = image[int(0.06 * height) : int(0.55 * height), : int(0.38 * width)]
    found = {}
    for geom in ("mass1", "mass2", "link1"):  # link2 has link1's material
        rows, cols = np.nonzero(material_mask(view, material_rgba(model, geom)))
        if rows.size < 12:
            return None
        found[geom] = np.column_stack([cols, rows]).astype(float)
    return found


def upper_arm(arm: dict[str, np.ndarray]) -> tuple[np.ndarray, float]:
    """The shoulder-to-elbow direction on the screen (y up) and the upper arm's length [px].

    The links share a material: the pixels along the elbow-to-tip segment (and around the
    elbow sphere) are the forearm's, the rest the upper arm's, whose centroid is its middle.
    """
    elbow, tip = arm["mass1"].mean(axis=0), arm["mass2"].mean(axis=0)
    radius = np.sqrt(len(arm["mass1"]) / np.pi)  # the elbow sphere's, on the screen
    forearm = tip - elbow
    length = np.linalg.norm(forearm)
    along = forearm / length
    rel = arm["link1"] - elbow
    proj = rel @ along
    off = np.abs(rel @ np.array([-along[1], along[0]]))
    on_forearm = (proj > -radius) & (proj < length + radius) & (off < 1.5 * radius)
    near_elbow = np.linalg.norm(rel, axis=1) < 1.2 * radius
    upper = arm["link1"][~on_forearm & ~near_elbow]
    assert len(upper) >= 12, f"only {len(upper)} upper-arm pixels"
    middle = upper.mean(axis=0)
    return (elbow - middle) * [1, -1], 2 * float(np.linalg.norm(elbow - middle))


def test_the_served_web_viewer_shows_the_arm_in_a_browser(tmp_path):
    """Slow by nature: a `twolink simulate --serve` process, rerun's web viewer (some 30 MB
    of wasm) compiled by headless Chromium and drawn in software (SwiftShader) before the
    screenshot is read: 10-13 s of Chromium's CPU at 960 x 600 (19 s at 1280 x 800). It starts
    first (tests/conftest.py)."""
    model = load_model()
    out = tmp_path / "run"
    grpc_port, web_port = free_port(), free_port()
    server = subprocess.Popen(
        [
            sys.executable, "-m", "twolink_mj", "simulate", "--out", str(out),
            "--duration", "1", "--serve", "--headless",
            "--grpc-port", str(grpc_port), "--web-port", str(web_port),
        ],
        env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    browser: subprocess.Popen[bytes] | None = None
    arm = None
    try:
        assert server.stdout is not None
        first = server.stdout.readline()
        assert "streaming the run as it runs: web viewer http" in first, first
        url = first.split("web viewer ")[1].split()[0]
        assert url.startswith(f"http://127.0.0.1:{web_port}/?url=rerun%2Bhttp"), url
        assert f"127.0.0.1%3A{grpc_port}%2Fproxy" in url, url
        # Opened as soon as the run starts streaming: the viewer shows the run so far.
        profile = tmp_path / "chromium-profile"
        with (tmp_path / "chromium.log").open("wb") as log:
            browser = subprocess.Popen(
                ["chromium", *CHROMIUM_FLAGS, f"--user-data-dir={profile}", url],
                env=ENV,
                stdout=log,
                stderr=log,
                start_new_session=True,  # with its zygote, GPU and renderer processes
            )
        deadline = time.monotonic() + SHOT_TIMEOUT
        with devtools(profile, deadline) as tools:
            tools.call(
                "Emulation.setDeviceMetricsOverride",
                page=True,
                width=WIDTH,
                height=HEIGHT,
                deviceScaleFactor=1,
                mobile=False,
            )
            while arm is None:
                assert browser.poll() is None, f"Chromium exited ({browser.returncode})"
                assert server.poll() is None, "simulate --serve ended early"
                assert time.monotonic() < deadline, (
                    f"no arm drawn within {SHOT_TIMEOUT:g} s (last: {tmp_path / 'shot.png'})"
                )
                image = tools.screenshot()
                iio.imwrite(tmp_path / "shot.png", image)
                arm = arm_pixels(image, model)
                if arm is None:
                    time.sleep(0.5)
        seen = first
        while "serving the recording" not in seen:
            line = server.stdout.readline()
            assert line, "simulate --serve ended early"
            seen += line
    finally:
        if browser is not None:
            os.killpg(browser.pid, signal.SIGTERM)
            try:
                browser.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(browser.pid, signal.SIGKILL)
                browser.wait()
        server.send_signal(signal.SIGINT)
        try:
            _, err = server.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            server.kill()
            _, err = server.communicate()
    assert server.returncode == 0 and "stopped serving" in err, err

    # The arm drawn is the run's arm at one of its instants: the shoulder-to-elbow direction on
    # the screen is the run's at some row (it sweeps some 190 degrees over the run, so the row
    # tells the instant shown), and the upper arm and forearm keep the links' proportions.
    traj = load_trajectory(out / "trajectory.npz")
    direction, upper_px = upper_arm(arm)
    cos = traj.elbow @ direction / (np.linalg.norm(traj.elbow, axis=1) * np.linalg.norm(direction))
    row = int(np.argmax(cos))
    angle = float(np.degrees(np.arccos(np.clip(cos[row], -1.0, 1.0))))
    assert angle < 5.0, (
        f"the upper arm on screen is {angle:.1f} deg from the run's nearest pose "
        f"(t = {traj.t[row]:.3f} s)"
    )
    forearm_px = float(np.linalg.norm(arm["mass2"].mean(axis=0) - arm["mass1"].mean(axis=0)))
    links = np.linalg.norm(traj.elbow[row]) / np.linalg.norm(traj.tip[row] - traj.elbow[row])
    assert upper_px / forearm_px == pytest.approx(links, rel=0.25)

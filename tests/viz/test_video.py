"""Videos of saved runs: the files decode to the frames asked for, the picture matches the
physics (the tip's pixels sit where the camera's own matrices project the simulated tip), the
ghost and the trail are where the target and the past tip are, and a bad GL backend is refused
with the fix named and no file left behind."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import mujoco
import numpy as np
import pytest

from twolink_mj.cli.main import main
from twolink_mj.errors import ConfigError
from twolink_mj.runs.folder import load_trajectory
from twolink_mj.viz.gl_backend import RenderError, prefer_headless
from twolink_mj.viz.render_scene import CameraSpec
from twolink_mj.viz.video import VideoOptions, encode, iter_frames, load_run, trail_rows


@pytest.fixture(scope="module")
def default_run(tmp_path_factory, require_system) -> Path:
    """The paper's default run, rendered by ``twolink simulate --video`` as a user would."""
    require_system("egl")
    out = tmp_path_factory.mktemp("video") / "run"
    assert main(["simulate", "--out", str(out), "--video"]) == 0
    return out


def decode(path: Path) -> np.ndarray:
    return iio.imread(path, index=None)


def project(model: mujoco.MjModel, data: mujoco.MjData, cam: int, point, width: int, height: int):
    """Pixel coordinates (u right, v down, from the image's top-left corner) of a world point,
    from the camera's pose and fovy alone (a pinhole looking along its -z axis)."""
    rel = np.asarray(point) - data.cam_xpos[cam]
    x, y, z = data.cam_xmat[cam].reshape(3, 3).T @ rel
    focal = 0.5 * height / math.tan(math.radians(model.cam_fovy[cam]) / 2)
    return width / 2 + focal * x / -z, height / 2 - focal * y / -z


def centroid(mask: np.ndarray) -> tuple[float, float, int]:
    """(u, v) centre of the pixels in ``mask`` (pixel centres at +0.5) and their count."""
    v, u = np.nonzero(mask)
    return float(u.mean() + 0.5), float(v.mean() + 0.5), int(u.size)


def red(frame: np.ndarray) -> np.ndarray:
    """The tip sphere's pixels: material rgba 0.95 0.1 0.1, shaded."""
    r, g, b = (frame[..., i].astype(float) for i in range(3))
    return (r > 90) & (g < 0.35 * r) & (b < 0.35 * r)


def tip_world(model: mujoco.MjModel, data: mujoco.MjData, q) -> np.ndarray:
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    return data.geom_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "mass2")].copy()


def test_simulate_video_on_defaults_decodes_to_duration_times_fps_frames(default_run):
    video = decode(default_run / "video.mp4")
    assert video.shape == (3 * 30, 480, 640, 3)
    assert not any(p.name.startswith(".") for p in default_run.iterdir() if p.suffix == ".mp4")


def test_the_mp4_holds_the_rendered_frames_at_40_db(default_run):
    """The encoder's settings keep every decoded frame close to the frame rendered for it.

    Slow by nature: the default video's 90 frames are rendered again and its mp4 decoded.
    """
    model, traj, metrics = load_run(default_run)
    rendered = np.stack(list(iter_frames(model, traj, VideoOptions(), metrics=metrics)))
    video = decode(default_run / "video.mp4")
    assert video.shape == rendered.shape
    err = (video.astype(float) - rendered) ** 2
    psnr = 10 * np.log10(255**2 / err.reshape(len(video), -1).mean(axis=1))
    assert psnr.min() > 39.5, psnr.min()  # yuv420p's halved chroma costs most of the error


def test_tip_pixels_sit_on_the_projected_simulated_tip(default_run):
    model, traj, _ = load_run(default_run)
    data = mujoco.MjData(model)
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "front")
    video = decode(default_run / "video.mp4")
    # From rest, through the fastest part of the swing, to the end where the arm covers its ghost.
    for i in (0, 6, 12, 18, 24, 36, 60, 89):
        tip = tip_world(model, data, traj.q[round(i / 30 / traj.timestep)])
        u, v = project(model, data, cam, tip, 640, 480)
        # Look 3 radii around the projection: far enough to see a misplaced sphere whole.
        u0, v0 = int(u) - 20, int(v) - 20
        cu, cv, n = centroid(red(video[i, v0 : v0 + 41, u0 : u0 + 41]))
        assert 60 < n < 250, (i, n)  # one sphere of 0.08 m, about 6.6 px radius
        assert math.hypot(u0 + cu - u, v0 + cv - v) < 2.5, (i, (u0 + cu, v0 + cv), (u, v))


def test_ghost_and_trail_are_where_the_target_and_the_past_tip_are(default_run):
    model, traj, metrics = load_run(default_run)
    data = mujoco.MjData(model)
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "front")
    options = VideoOptions(width=320, height=240, fps=4, start=0.0, end=0.75, text=False)
    frames = list(iter_frames(model, traj, options, metrics=metrics))
    assert len(frames) == 3
    last = frames[-1].astype(float)  # t = 0.5 s
    r, g, b = last[..., 0], last[..., 1], last[..., 2]
    # The ghost's tip: translucent green over the backdrop, at the target's projection.
    u, v = project(model, data, cam, tip_world(model, data, traj.q_target[0]), 320, 240)
    green = (g > r + 25) & (g > b + 25)
    assert green[int(v) - 1 : int(v) + 2, int(u) - 1 : int(u) + 2].all(), (u, v)
    # The trail: magenta pixels on the tip's projections at earlier instants, none without it.
    magenta = (r > 150) & (b > 0.6 * r) & (g < 0.45 * r)
    for t in (0.1, 0.2, 0.3, 0.4):
        tu, tv = project(
            model, data, cam, tip_world(model, data, traj.q[round(t / traj.timestep)]), 320, 240
        )
        window = magenta[int(tv) - 2 : int(tv) + 3, int(tu) - 2 : int(tu) + 3]
        assert window.any(), (t, tu, tv)
    bare = list(
        iter_frames(
            model,
            traj,
            VideoOptions(
                width=320, height=240, fps=4, start=0.5, end=0.75, text=False, trail=False
            ),
        )
    )
    b_r, b_g, b_b = (bare[0][..., i].astype(float) for i in range(3))
    assert magenta.sum() > 30 and not ((b_r > 150) & (b_b > 0.6 * b_r) & (b_g < 0.45 * b_r)).any()


def test_free_camera_with_the_front_cameras_pose_gives_the_same_picture(default_run):
    model, traj, _ = load_run(default_run)
    common = dict(width=160, height=120, fps=2, start=0.0, end=1.0, text=False)
    front = list(iter_frames(model, traj, VideoOptions(**common)))
    # The front camera sits at (0, -6.04, 0) looking along +y; the model's free-camera fovy
    # is 45, as its.
    assert model.vis.global_.fovy == model.cam_fovy[0]
    assert model.cam_pos[0].tolist() == [0, -6.04, 0]
    free = CameraSpec(name=None, lookat=(0, 0, 0), distance=6.04, azimuth=90, elevation=0)
    other = list(iter_frames(model, traj, VideoOptions(camera=free, **common)))
    tilted = list(
        iter_frames(model, traj, VideoOptions(camera=CameraSpec(name=None, azimuth=60), **common))
    )
    for a, b, c in zip(front, other, tilted, strict=True):
        assert np.abs(a.astype(int) - b.astype(int)).mean() < 0.5
        assert np.abs(a.astype(int) - c.astype(int)).mean() > 5


def test_render_evens_odd_sizes_says_so_and_writes_the_gif(default_run, tmp_path, capsys):
    out = tmp_path / "clip.mp4"
    args = [
        "render",
        str(default_run),
        "-o",
        str(out),
        "--resolution",
        "161x121",
        "--fps",
        "20",
        "--start",
        "0.5",
        "--end",
        "1.7",
        "--gif",
        "--no-text",
    ]
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "162x122" in err and "161x121" in err
    assert decode(out).shape == (24, 122, 162, 3)
    assert decode(out.with_suffix(".gif")).shape[:3] == (24, 122, 162)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.gif", "clip.mp4"]


def test_text_overlay_changes_only_its_corners(default_run):
    model, traj, metrics = load_run(default_run)
    common = dict(fps=2, start=1.0, end=1.5, trail=False)
    with_text = next(iter_frames(model, traj, VideoOptions(**common), metrics=metrics)).astype(int)
    without = next(iter_frames(model, traj, VideoOptions(text=False, **common))).astype(int)
    changed = np.abs(with_text - without).sum(axis=2) > 0
    assert changed[:90, :200].mean() > 0.5  # time, angles, errors, torques, top left
    assert changed[-45:, :200].mean() > 0.5  # settling and overshoot, bottom left
    assert not changed[120:400, :].any() and not changed[:, 320:].any()


def test_a_failed_encode_leaves_no_file_and_keeps_the_old_one(tmp_path):
    path = tmp_path / "video.mp4"
    path.write_bytes(b"previous video")

    def frames():
        for _ in range(3):
            yield np.zeros((32, 32, 3), np.uint8)
        raise RenderError("GL context lost")

    with pytest.raises(RenderError):
        encode(frames(), path, size=(32, 32), fps=10, gif_path=tmp_path / "video.gif")
    assert path.read_bytes() == b"previous video"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["video.mp4"]


def _cli(args, env_changes, cwd):
    env = {
        k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")
    }
    env.update(env_changes)
    return subprocess.run(
        [sys.executable, "-m", "twolink_mj", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=120,
    )


@pytest.mark.parametrize(
    ("env", "says"),
    [
        ({"MUJOCO_GL": "nonsense"}, "'nonsense' is not an OpenGL backend"),
        ({"MUJOCO_GL": "glfw"}, "there is no display"),
    ],
    ids=["invalid", "missing"],
)
def test_bad_backend_is_refused_with_the_fix_and_no_file(default_run, tmp_path, env, says):
    out = tmp_path / "clip.mp4"
    proc = _cli(["render", str(default_run), "-o", str(out), "--end", "0.5"], env, tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert says in proc.stderr and "MUJOCO_GL=egl" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_headless_default_is_egl_and_renders(default_run, tmp_path):
    env: dict[str, str] = {}
    prefer_headless(env)
    assert env == {"MUJOCO_GL": "egl"}
    for kept in ({"DISPLAY": ":0"}, {"MUJOCO_GL": "osmesa"}):
        env = dict(kept)
        prefer_headless(env)
        assert env == kept
    # Nothing set and no display: a fresh process picks EGL by itself and renders.
    out = tmp_path / "clip.mp4"
    proc = _cli(
        ["render", str(default_run), "-o", str(out), "--end", "0.5", "--fps", "10"], {}, tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    assert decode(out).shape == (5, 480, 640, 3)


def test_simulate_video_with_invalid_backend_refuses_before_simulating(tmp_path):
    # Two fresh processes: MuJoCo reads MUJOCO_GL once, at import.
    proc = _cli(
        ["simulate", "--out", str(tmp_path / "run"), "--video"], {"MUJOCO_GL": "nonsense"}, tmp_path
    )
    assert proc.returncode == 2 and "MUJOCO_GL=egl" in proc.stderr
    assert not (tmp_path / "run").exists()
    # Without --video the same environment still simulates.
    proc = _cli(
        ["simulate", "--out", str(tmp_path / "run"), "--duration", "0.1"],
        {"MUJOCO_GL": "nonsense"},
        tmp_path,
    )
    assert proc.returncode == 0, proc.stderr


def test_trail_keeps_every_dropped_point_within_tolerance(rng):
    s = np.linspace(0, 3, 2000)
    path = np.stack(
        [np.cos(s) + 0.01 * rng.standard_normal(s.size), np.zeros_like(s), np.sin(2 * s)], axis=1
    )
    kept = trail_rows(path, tolerance=0.02)
    assert kept[0] == 0 and kept[-1] == len(path) - 1 and len(kept) < 0.2 * len(path)
    for a, b in zip(kept[:-1], kept[1:], strict=True):
        p, q = path[a], path[b]
        pts = path[a : b + 1]
        s_ = np.clip((pts - p) @ (q - p) / ((q - p) @ (q - p)), 0, 1)
        assert np.linalg.norm(pts - p - s_[:, None] * (q - p), axis=1).max() <= 0.02 + 1e-12
    line = np.outer(np.linspace(0, 1, 50), [1.0, 0.0, 2.0])
    assert trail_rows(line, tolerance=1e-9).tolist() == [0, 49]


@pytest.mark.parametrize(
    ("kwargs", "says"),
    [
        (dict(fps=0), "fps"),
        (dict(fps=1000), "fps"),
        (dict(width=8), "width"),
        (dict(height=1.5), "height"),
        (dict(start=1.0, end=0.5), "after start"),
        (dict(quality="ultra"), "fast, standard, high"),
        (dict(path=Path("a.avi")), ".mp4"),
    ],
)
def test_bad_options_are_refused_naming_the_value(kwargs, says):
    with pytest.raises(ConfigError, match=says):
        VideoOptions(**kwargs)


def test_span_outside_the_run_and_unknown_camera_are_refused(default_run, tmp_path, capsys):
    assert main(["render", str(default_run), "-o", str(tmp_path / "a.mp4"), "--end", "5"]) == 2
    assert "outside the run, which covers 0..3 s" in capsys.readouterr().err
    assert (
        main(["render", str(default_run), "-o", str(tmp_path / "a.mp4"), "--camera", "side"]) == 2
    )
    assert "'front'" in capsys.readouterr().err
    assert main(["render", str(tmp_path / "nothing")]) == 2
    assert "not a run folder" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
    assert load_trajectory(default_run / "trajectory.npz").n == 3001


def test_a_tracking_runs_reference_path_is_drawn_where_its_tip_path_projects(tmp_path):
    out = tmp_path / "circle"
    assert main(["simulate", "--reference", "circle", "--duration", "2", "--out", str(out)]) == 0
    model, traj, _ = load_run(out)
    assert traj.tip_target is not None
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "front")
    common = dict(width=320, height=240, fps=4, start=0.0, end=0.5, text=False, ghost=False)
    _, drawn = list(iter_frames(model, traj, VideoOptions(**common)))
    bare, _ = list(iter_frames(model, traj, VideoOptions(trail=False, **common)))

    def green(image):
        r, g, b = (image[..., i].astype(float) for i in range(3))
        return (g > r + 40) & (g > b + 25)

    # Ahead of the tip (t > 0.25 s, the frame's instant), where no trail has been yet.
    for t in (0.6, 0.9, 1.2, 1.5):
        x, y = traj.tip_target[round(t / traj.timestep)]
        u, v = project(model, data, cam, (x, 0.0, y), 320, 240)
        assert green(drawn)[int(v) - 2 : int(v) + 3, int(u) - 2 : int(u) + 3].any(), (t, u, v)
    assert green(drawn).sum() > 100 and not green(bare).any()


def test_metrics_overlay_says_n_a_for_a_moving_reference_and_reads_a_step():
    from twolink_mj.viz.video import metrics_text

    joint = {"settling_time": 0.732, "overshoot_pct": 4.33, "offset": -8.1e-4, "band": 0.05,
             "band_reference": "step"}  # fmt: skip
    step = metrics_text({"joint1": joint, "joint2": joint})
    assert step is not None and "0.732, 0.732" in step.values and "4.33, 4.33" in step.values
    moving = {k: None for k in ("settling_time", "overshoot_pct")}
    overlay = metrics_text(
        {"reference": "moving", "joint1": {**joint, **moving}, "joint2": {**joint, **moving}}
    )
    assert overlay is not None and overlay.values.splitlines()[0] == "n/a, n/a"
    assert overlay.values.splitlines()[2] == "n/a, n/a"


def test_metrics_table_marks_a_moving_references_step_rows_n_a():
    from twolink_mj.control.reference import QuinticReference
    from twolink_mj.runs.config import PAPER_Q0, PAPER_QD, RunConfig, execute
    from twolink_mj.viz.metrics_table import metrics_markdown

    config = RunConfig(duration=0.5, reference=QuinticReference(PAPER_Q0, PAPER_QD, 0.4))
    metrics = execute(config).metrics
    assert metrics.moving
    text = metrics_markdown(metrics)
    assert "| overshoot | n/a | n/a | rad |" in text and "n/a: the reference moves" in text
    assert "| drift, last 10 % |" in text

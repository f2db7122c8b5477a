"""Frames per second of each rendering preset, against MuJoCo's bare scene in the same run.

For each preset: the bare scene (``mujoco.Renderer`` drawing the arm alone, with the preset's
shadows and multisampling), the decorated frames of ``twolink render`` (backdrop, ghost, trail,
text), and the whole command's work (load the run, render, encode the mp4). The best of several
repeats is kept, so the ratios hold on a noisy shared machine. The default preset must make the
paper's 3 s run at 30 fps and 640x480 (90 frames) in at most 2.5x the bare scene's time for
those frames (issue 21), measured in the same run. CPU time (the renderer's threads and ffmpeg
included) is printed beside wall time: on a loaded machine it moves far less.

    python scripts/bench_render.py [--resolution 640x480] [--fps 30] [--repeats 3]
        [--quality fast]
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import io
import os
import tempfile
import time
from pathlib import Path

import mujoco

from twolink_mj.cli.main import main as twolink
from twolink_mj.cli.render import resolution
from twolink_mj.viz.render_scene import DEFAULT_QUALITY, QUALITY_PRESETS, make_camera
from twolink_mj.viz.video import VideoOptions, frame_rows, iter_frames, load_run, render_run

GOAL_RATIO = 2.5  # the whole default video over the bare scene's frames


def bare_scene(model, traj, options: VideoOptions) -> tuple[float, float]:
    """Wall and CPU seconds for ``mujoco.Renderer`` to draw the frames' poses, nothing added.

    Issue 21's baseline: MuJoCo's own renderer (its context made inside the timing, as the
    video makes its own), with the preset's multisampling, shadows and reflections.
    """
    _, rows = frame_rows(traj, options)
    quality = QUALITY_PRESETS[options.quality]
    plain = copy.copy(model)
    plain.vis.quality.offsamples = quality.multisamples
    camera = make_camera(plain, options.camera)
    data = mujoco.MjData(plain)
    width, height = options.size
    start, cpu = time.perf_counter(), cpu_seconds()
    with mujoco.Renderer(plain, height, width) as renderer:
        for row in rows:
            data.qpos[:] = traj.q[row]
            mujoco.mj_forward(plain, data)
            renderer.update_scene(data, camera)
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = quality.shadows
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = quality.shadows
            renderer.render()
    return time.perf_counter() - start, cpu_seconds() - cpu


def decorated(model, traj, metrics, options: VideoOptions) -> float:
    """Seconds to render the frames ``twolink render`` encodes."""
    start = time.perf_counter()
    for _ in iter_frames(model, traj, options, metrics=metrics):
        pass
    return time.perf_counter() - start


def cpu_seconds() -> float:
    """CPU time of this process (renderer threads included) and of its finished children."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def whole_video(run_dir: Path, options: VideoOptions) -> tuple[float, float]:
    """Wall and CPU seconds for ``render_run``: read the run, render, encode (ffmpeg), rename."""
    start, cpu = time.perf_counter(), cpu_seconds()
    render_run(run_dir, options)
    return time.perf_counter() - start, cpu_seconds() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolution", type=resolution, default=(640, 480), metavar="WxH")
    parser.add_argument("--fps", type=float, default=30.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--quality",
        choices=tuple(QUALITY_PRESETS),
        action="append",
        default=None,
        help="only this preset (repeatable) [default: all]",
    )
    args = parser.parse_args()
    presets = args.quality or list(QUALITY_PRESETS)
    width, height = args.resolution
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        with contextlib.redirect_stdout(io.StringIO()):
            twolink(["simulate", "--out", str(run_dir)])
        model, traj, metrics = load_run(run_dir)
        print(f"{width}x{height}, {args.fps:g} fps, the paper's {traj.t[-1]:g} s run, ", end="")
        print(f"best of {args.repeats}; fps = frames per wall-clock second")
        print(f"  {'preset':9}{'bare scene':>11}{'frames':>8}{'ratio':>7}", end="")
        print(f"{'video':>8}{'video wall [s]':>16}{'video CPU [s]':>15}{'bare CPU [s]':>14}")
        videos = {}
        for name in presets:
            options = VideoOptions(fps=args.fps, width=width, height=height, quality=name)
            n = len(frame_rows(traj, options)[0])
            bare = bare_cpu = frames = wall = cpu = float("inf")
            for _ in range(args.repeats):
                b, bc = bare_scene(model, traj, options)
                bare, bare_cpu = min(bare, b), min(bare_cpu, bc)
                frames = min(frames, decorated(model, traj, metrics, options))
                w, c = whole_video(run_dir, options)
                wall, cpu = min(wall, w), min(cpu, c)
            videos[name] = (n, wall, bare, cpu, bare_cpu)
            print(f"  {name:9}{n / bare:11.1f}{n / frames:8.1f}{frames / bare:7.2f}", end="")
            print(f"{n / wall:8.1f}{wall:16.3f}{cpu:15.3f}{bare_cpu:14.3f}")
    print("ratio = decorated frames / bare scene; video = read run + render + encode mp4")
    if DEFAULT_QUALITY in videos:
        n, wall, bare, cpu, bare_cpu = videos[DEFAULT_QUALITY]
        print(
            f"default preset ({DEFAULT_QUALITY}): {n} frames rendered and encoded in {wall:.3f} s"
            f" = {wall / bare:.2f}x the bare scene's {bare:.3f} s for them "
            f"(goal <= {GOAL_RATIO:g}x); CPU {cpu:.3f} s = {cpu / bare_cpu:.2f}x the bare "
            f"scene's {bare_cpu:.3f} s"
        )


if __name__ == "__main__":
    main()

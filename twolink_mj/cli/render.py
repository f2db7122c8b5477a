"""``twolink render RUN_DIR``: an mp4 (and GIF) of a saved run, rendered headlessly.

The video options are shared: :func:`add_video_arguments` adds them to any subcommand (with a
``--video`` switch and ``--video-`` prefixed names there), :func:`video_options_from_args`
checks them before any work is done, and :func:`render_from_args` renders a run folder after
the run has been written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from twolink_mj.cli.options import number
from twolink_mj.cli.progress import Progress, add_quiet
from twolink_mj.errors import ConfigError
from twolink_mj.viz.choices import DEFAULT_QUALITY, MAX_FPS, QUALITY_PRESETS, VIDEO
from twolink_mj.viz.gl_backend import check_rendering, resolve_backend

if TYPE_CHECKING:
    from twolink_mj.viz.render_scene import CameraSpec
    from twolink_mj.viz.video import VideoOptions

COMMAND = "render"
ORDER = 20
HELP = "render a saved run folder to video.mp4 (and video.gif), headlessly"
DESCRIPTION = (
    "Render the trajectory saved by `twolink simulate --out RUN_DIR` to an H.264 mp4: the arm "
    "from the MJCF's front camera (the paper's x-y view), the target configuration as a green "
    "ghost, the tip's trail, and time, angles, errors and torques on the frames. Frames come "
    "from the saved states; nothing is simulated again. Without a display, MUJOCO_GL=egl is "
    "used unless MUJOCO_GL is set."
)
FREE_CAMERA = "free"


def resolution(text: str) -> tuple[int, int]:
    """``WIDTHxHEIGHT`` in pixels, e.g. ``640x480``."""
    parts = text.lower().replace("×", "x").split("x")
    try:
        width, height = (int(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: give WIDTHxHEIGHT in pixels, e.g. 640x480"
        ) from None
    return width, height


def point(text: str) -> tuple[float, float, float]:
    """Three comma-separated coordinates [m], e.g. ``0,0,0.5``."""
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"{text!r}: give x,y,z [m], e.g. 0,0,0.5")
    x, y, z = (number(p) for p in parts)
    return x, y, z


def add_video_arguments(parser: argparse.ArgumentParser, *, switch: bool = True) -> None:
    """The video options; with ``switch``, a ``--video`` flag and ``--video-`` prefixed names.

    Args:
        parser: the subcommand's parser.
        switch: True on commands that render only when asked (``simulate``,
            ``reproduce-paper``); False on ``render`` itself, whose options need no prefix.
    """
    p = "--video-" if switch else "--"
    g = parser.add_argument_group(
        "video (headless: MUJOCO_GL=egl unless MUJOCO_GL is set or there is a display)"
    )
    if switch:
        g.add_argument(
            "--video",
            action="store_true",
            help=f"also render {VIDEO} into the output folder from the saved trajectory",
        )
    g.add_argument(
        f"{p}fps",
        dest="video_fps",
        metavar="FPS",
        type=number,
        default=30.0,
        help=f"frames per second, and samples of simulated time per second, 1..{MAX_FPS:g} "
        "[default: 30]",
    )
    g.add_argument(
        f"{p}resolution",
        dest="video_resolution",
        type=resolution,
        default=(640, 480),
        metavar="WxH",
        help="frame size [px]; odd sizes are rounded up to even for H.264 [default: 640x480]",
    )
    g.add_argument(
        f"{p}start",
        dest="video_start",
        metavar="S",
        type=number,
        default=None,
        help="first simulated instant shown [s] [default: start of the run]",
    )
    g.add_argument(
        f"{p}end",
        dest="video_end",
        metavar="S",
        type=number,
        default=None,
        help="simulated instant where the video ends [s] [default: end of the run]",
    )
    g.add_argument(
        f"{p}quality",
        dest="video_quality",
        choices=tuple(QUALITY_PRESETS),
        default=DEFAULT_QUALITY,
        help="fast: no shadows, no anti-aliasing; standard: 4x anti-aliasing; "
        f"high: also shadows (about 4x slower than fast) [default: {DEFAULT_QUALITY}]",
    )
    g.add_argument(
        f"{p}camera",
        dest="video_camera",
        default=None,
        metavar="NAME",
        help=f"a camera of the MJCF, or '{FREE_CAMERA}' for a free camera [default: front, "
        "or free when a free-camera option is given]",
    )
    g.add_argument(
        f"{p}lookat",
        dest="video_lookat",
        type=point,
        default=None,
        metavar="X,Y,Z",
        help="free camera: point looked at [m] [default: the model's centre]",
    )
    g.add_argument(
        f"{p}distance",
        dest="video_distance",
        metavar="M",
        type=number,
        default=None,
        help="free camera: distance from the look-at point [m] [default: MuJoCo's for the model]",
    )
    g.add_argument(
        f"{p}azimuth",
        dest="video_azimuth",
        metavar="DEG",
        type=number,
        default=None,
        help="free camera: azimuth about +z [deg]; 90 looks along +y like the front camera "
        "[default: the MJCF's, 90]",
    )
    g.add_argument(
        f"{p}elevation",
        dest="video_elevation",
        metavar="DEG",
        type=number,
        default=None,
        help="free camera: elevation [deg], negative looks down [default: the MJCF's, -45]",
    )
    g.add_argument(
        f"{p}gif",
        dest="video_gif",
        action="store_true",
        help="also write a GIF with the same frames next to the mp4",
    )
    g.add_argument(
        f"{p}no-ghost",
        dest="video_ghost",
        action="store_false",
        help="do not draw the target configuration",
    )
    g.add_argument(
        f"{p}no-trail", dest="video_trail", action="store_false", help="do not draw the tip's trail"
    )
    g.add_argument(
        f"{p}no-text",
        dest="video_text",
        action="store_false",
        help="do not write time, angles, errors, torques and metrics on the frames",
    )


def _camera_from_args(args: argparse.Namespace) -> CameraSpec:
    from twolink_mj.viz.render_scene import CameraSpec

    free = {
        "lookat": args.video_lookat,
        "distance": args.video_distance,
        "azimuth": args.video_azimuth,
        "elevation": args.video_elevation,
    }
    name = args.video_camera
    if name is None:
        name = FREE_CAMERA if any(v is not None for v in free.values()) else "front"
    return CameraSpec(name=None if name == FREE_CAMERA else name, **free)


def video_options_from_args(args: argparse.Namespace, *, probe: bool = True) -> VideoOptions | None:
    """Checked video options, or None when the command's ``--video`` was not given.

    Also checks that ``MUJOCO_GL`` names a backend, and with ``probe`` that it renders here (a
    small GL context is made and freed, about 0.3 s with EGL on a 2-core machine, once per
    process), so a command can refuse before it works or makes a folder.

    Raises:
        ConfigError: for a value out of range.
        RenderError: for an invalid ``MUJOCO_GL``, or one that cannot render here.
    """
    if not getattr(args, "video", True):
        return None
    from twolink_mj.viz.video import VideoOptions  # numpy, MuJoCo: only for a video

    width, height = args.video_resolution
    options = VideoOptions(
        fps=args.video_fps,
        width=width,
        height=height,
        start=args.video_start,
        end=args.video_end,
        camera=_camera_from_args(args),
        quality=args.video_quality,
        gif=args.video_gif,
        ghost=args.video_ghost,
        trail=args.video_trail,
        text=args.video_text,
        path=getattr(args, "video_output", None),
    )
    if probe:
        check_rendering()
    else:
        resolve_backend()
    return options


def render_from_args(run_dir: str | Path, args: argparse.Namespace) -> list[Path]:
    """Render ``run_dir`` as the video options in ``args`` ask; nothing without ``--video``.

    Prints a note on stderr when the size is evened, the frames' progress (none with
    ``args.quiet``), and a summary.

    Returns:
        The files written (none when ``--video`` was not given).

    Raises:
        ConfigError, ModelError, RenderError: see :func:`twolink_mj.viz.video.render_run`.
    """
    # No probe: the render itself opens a context at once (and a folder it made is removed
    # again if that fails); the commands that render after a run probed before it.
    options = video_options_from_args(args, probe=False)
    if options is None:
        return []
    if options.evened:
        print(
            f"video: H.264 needs even frame sizes; rendering {options.size[0]}x{options.size[1]} "
            f"instead of {options.width}x{options.height}",
            file=sys.stderr,
        )
    from twolink_mj.viz.video import render_run

    shown = Progress("render", "frames", quiet=getattr(args, "quiet", False))
    result = render_run(run_dir, options, progress=shown)
    width, height = result.size
    print(
        f"rendered {result.frames} frames ({width}x{height}, {result.fps:g} fps, from "
        f"t = {result.start:g} s, quality {options.quality}) in {result.wall_time:.2f} s: "
        + ", ".join(str(p) for p in result.paths)
    )
    return result.paths


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The render command's options."""
    parser.add_argument(
        "run_dir", type=Path, metavar="RUN_DIR", help="a folder written by twolink simulate --out"
    )
    parser.add_argument(
        "--output",
        "-o",
        dest="video_output",
        metavar="PATH",
        type=Path,
        default=None,
        help=f"the mp4 to write (a GIF goes next to it) [default: RUN_DIR/{VIDEO}]",
    )
    add_video_arguments(parser, switch=False)
    add_quiet(parser)


def run(args: argparse.Namespace) -> int:
    """Render the run folder (refusing an --output inside another run's folder)."""
    if args.video_output is not None:
        check_video_folder(args.run_dir, args.video_output)
    render_from_args(args.run_dir, args)
    return 0


def check_video_folder(run_dir: Path, output: Path) -> None:
    """Refuse an ``--output`` whose folder holds a run other than ``run_dir``.

    A video belongs to the run it shows: in that run's folder it is listed in its manifest
    (:func:`twolink_mj.viz.video.render_run`); in another run's folder it would be a file of
    neither. A folder that holds no run (or none yet) takes it.

    Raises:
        ConfigError: naming what the folder holds and what to give instead.
    """
    folder = Path(output).parent
    if folder.resolve() == Path(run_dir).resolve():
        return
    from twolink_mj.runs.folder import folder_contents

    contents = folder_contents(folder)
    if contents.kind is not None or contents.note:
        raise ConfigError(
            f"--output {str(output)!r} is in a folder that holds {contents.describe()}; the "
            "video would be mixed into that run: give a path in RUN_DIR, or in a folder that "
            "holds no run"
        )

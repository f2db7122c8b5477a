"""``twolink view RUN_DIR``: a saved run replayed in MuJoCo's interactive viewer."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from twolink_mj.cli.options import number
from twolink_mj.viz.choices import SPEEDS

COMMAND = "view"
ORDER = 25
HELP = "replay a saved run folder in MuJoCo's interactive viewer (needs a display)"
DESCRIPTION = (
    "Replay the trajectory saved by `twolink simulate --out RUN_DIR` in MuJoCo's own viewer, "
    "from the MJCF's front camera, with the target ghost, the tip's trail and a tracking run's "
    "reference path drawn as in the video. Keys: space play/pause, right/left arrow step "
    "1/30 s when paused, + / - speed, backspace or R restart, Esc free camera. Needs a "
    "display (DISPLAY or WAYLAND_DISPLAY); without one, run it under `xvfb-run` or use "
    "`twolink render`. Nothing is simulated again and nothing is written."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The view command's options."""
    parser.add_argument(
        "run_dir", type=Path, metavar="RUN_DIR", help="a folder written by twolink simulate --out"
    )
    parser.add_argument(
        "--start",
        type=number,
        default=None,
        metavar="S",
        help="simulated instant to open at [s] [default: the run's start]",
    )
    parser.add_argument(
        "--paused", action="store_true", help="open paused (space plays, arrows step)"
    )
    parser.add_argument(
        "--speed",
        type=number,
        default=1.0,
        metavar="X",
        help="simulated seconds per wall-clock second, one of "
        f"{', '.join(f'{s:g}' for s in SPEEDS)} (+ / - change it) [default: 1]",
    )


def run(args: argparse.Namespace) -> int:
    """Refuse without a display, read the run, then replay it until the window is closed."""
    from twolink_mj.viz.video import load_run
    from twolink_mj.viz.viewer import Playback, check_display, replay

    check_display()  # mujoco.viewer would end the process without a display
    model, traj, _ = load_run(args.run_dir)
    if traj.n >= 2:  # replay() refuses shorter runs itself
        Playback(float(traj.t[0]), float(traj.t[-1]), time=_or_nan(args.start), speed=args.speed)
    print(f"viewing {args.run_dir} ({traj.t[-1]:g} s); close the window to quit", file=sys.stderr)
    replay(
        model,
        traj,
        start=args.start,
        paused=args.paused,
        speed=args.speed,
        on_open=lambda: print("viewer open", flush=True),
    )
    return 0


def _or_nan(value: float | None) -> float:
    return float("nan") if value is None else value

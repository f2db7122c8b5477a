"""``twolink reproduce-paper``: Table I, Figs. 4-9 and the errata of Guechi et al. in one folder."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from twolink_mj.cli.render import add_video_arguments, render_from_args, video_options_from_args
from twolink_mj.experiments.paper.reproduce import CHOSEN_DIR, reproduce
from twolink_mj.runs.folder import output_lock, prepare_output_dir

COMMAND = "reproduce-paper"
ORDER = 30
HELP = "reproduce the paper's Table I and Figs. 4-9, and write errata.md"
DESCRIPTION = (
    "Run the four designs of Table I (w0 = 1, 4, 8, 9 rad/s, zeta = sqrt(2)/2) on the paper's "
    "maneuver under g = 9.81 and 10 m/s^2, and write table1.md and table1.csv (ours beside the "
    "printed values), fig4.png ... fig9.png for the chosen design (w0 = 4 rad/s, 0-3 s), its "
    "recording chosen-design.rrd and run folder chosen-design/, and errata.md, which settles "
    "each claim to check with this run's numbers. Takes a few seconds; --video adds "
    "chosen-design.mp4."
)
VIDEO_NAME = "chosen-design.mp4"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The reproduce-paper command's options."""
    parser.add_argument(
        "--out", type=Path, default=Path("runs/paper"), help="output folder [default: runs/paper]"
    )
    add_video_arguments(parser)


def _log(line: str) -> None:
    print(f"  {line}", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    """Reproduce everything into ``--out`` and print where it went and how long it took."""
    args.video_output = Path(args.out) / VIDEO_NAME
    video_options_from_args(args)  # refuse bad video options or MUJOCO_GL before any work
    out = prepare_output_dir(args.out)
    start = time.perf_counter()
    with output_lock(out):
        result = reproduce(out, log=_log)
    elapsed = time.perf_counter() - start
    fit = result.findings.fit
    print(
        f"reproduced Table I and Figs. 4-9 in {elapsed:.2f} s "
        f"(g = {fit.gravity:g} m/s² fits {fit.n_within} of {len(fit.cells)} torque cells)"
    )
    print(f"wrote into {out}: " + ", ".join(str(p.relative_to(out)) for p in result.files))
    render_from_args(out / CHOSEN_DIR, args)
    return 0

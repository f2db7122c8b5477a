"""``twolink reproduce-paper``: Table I, Figs. 4-9 and the errata of Guechi et al. in one folder."""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path

from twolink_mj.cli.output_options import add_output
from twolink_mj.cli.progress import Progress, add_quiet
from twolink_mj.cli.render import add_video_arguments, render_from_args, video_options_from_args
from twolink_mj.runs.choices import PAPER_DURATION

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
    add_output(parser, Path("runs/paper"))
    add_video_arguments(parser)
    add_quiet(parser)


def _stages(quiet: bool) -> Callable[[str], None]:
    """``reproduce``'s log as progress: a line starts a stage, so the ones before it are done."""
    from twolink_mj.experiments.paper.reproduce import STAGES

    shown = Progress("reproduce-paper", "stages", quiet=quiet)
    done = 0

    def log(line: str) -> None:
        nonlocal done
        shown(done, STAGES, line)
        done += 1

    return log


def run(args: argparse.Namespace) -> int:
    """Reproduce everything into ``--out`` and print where it went and how long it took.

    Everything, the video included, is staged and swapped into ``--out`` at the end
    (``runs/staging.py``): an interrupt or a failed write leaves the previous folder as it was.
    """
    # Imported here: matplotlib and rerun, which `reproduce-paper --help` does not need.
    from twolink_mj.experiments.paper.reproduce import CHOSEN_DIR, reproduce
    from twolink_mj.plant.mjcf import load_model
    from twolink_mj.runs.folder import list_in_manifest, run_folder
    from twolink_mj.viz.video import check_before_run

    args.video_output = Path(args.out) / VIDEO_NAME
    options = video_options_from_args(args)  # refuse bad video options or MUJOCO_GL first
    if options is not None:
        check_before_run(options, load_model(), duration=PAPER_DURATION)
    start = time.perf_counter()
    with (
        run_folder(args.out, COMMAND, overwrite=args.overwrite) as folder,
        folder.staged() as stage,
    ):
        out = folder.path
        log = _stages(args.quiet)
        result = reproduce(stage.dir, log=log)
        args.video_output = stage.dir / VIDEO_NAME
        video = render_from_args(stage.dir / CHOSEN_DIR, args)
        if video:
            list_in_manifest(stage.dir, video)
        paths = stage.commit()
    log("")  # the last stage done
    elapsed = time.perf_counter() - start
    fit = result.findings.fit
    print(
        f"reproduced Table I and Figs. 4-9 in {elapsed:.2f} s "
        f"(g = {fit.gravity:g} m/s² fits {fit.n_within} of {len(fit.cells)} torque cells)"
    )
    print(f"wrote into {out}: " + ", ".join(str(p.relative_to(out)) for p in paths))
    return 0

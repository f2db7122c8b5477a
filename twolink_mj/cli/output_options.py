"""``--out`` and ``--overwrite``: where a command writes, under one rule for every folder.

A command writes only into a folder that is new, empty, or holds a run of its own kind (which
it replaces; a sweep resumes). A folder holding another command's run, or anything that is not
a run, is refused with exit 2 unless ``--overwrite`` is given (:func:`twolink_mj.runs.folder.
run_folder`). ``simulate --replay RUN`` without ``--out`` writes beside the replayed run, into
a new ``RUN-replay`` (``RUN-replay-2``, ...), never over the run it replays.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_output(parser: argparse.ArgumentParser, default: Path, *, replay: bool = False) -> None:
    """``--out`` (``default`` unless given) and ``--overwrite``.

    Args:
        parser: the command's parser.
        default: the folder written without ``--out``.
        replay: the command has ``--replay``: without ``--out`` a replay gets a new folder, so
            ``--out`` defaults to None and :func:`output_dir` picks.
    """
    more = "; with --replay RUN, a new folder RUN-replay beside it" if replay else ""
    parser.add_argument(
        "--out",
        type=Path,
        default=None if replay else default,
        help=f"output folder: new, empty, or this command's earlier run, which is replaced "
        f"[default: {default}{more}]",
    )
    parser.set_defaults(_default_out=default)
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="write into --out even when it holds another command's run or files that are not "
        "a run; they are removed (only once the new run is written, except by a sweep, which "
        "clears the folder when it starts)",
    )


def output_dir(args: argparse.Namespace) -> Path:
    """The folder the command writes: ``--out``, its default, or a replay's new folder."""
    if args.out is not None:
        return Path(args.out)
    replay = getattr(args, "replay", None)
    if replay is None:
        return Path(args._default_out)
    run_dir = Path(replay)
    run_dir = run_dir.parent if run_dir.name == "manifest.json" or run_dir.is_file() else run_dir
    return replay_folder(run_dir)


def replay_folder(run_dir: Path) -> Path:
    """``RUN-replay``, or ``RUN-replay-2``, ... : the first such sibling that is new or empty."""
    from twolink_mj.runs.folder import folder_contents  # numpy: not for --help

    base = run_dir if run_dir.name else run_dir.absolute()
    for n in range(1, 10_000):
        candidate = base.with_name(f"{base.name}-replay" + (f"-{n}" if n > 1 else ""))
        if folder_contents(candidate).empty and not candidate.is_file():
            return candidate
    raise AssertionError("unreachable: 10000 replays")  # pragma: no cover

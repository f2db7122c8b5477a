"""Wall time of ``twolink`` commands against importing what they cannot avoid, in one run.

The baseline is a fresh ``python -c "import mujoco, rerun, numpy"``: a default ``twolink
simulate`` needs all three (it writes run.rrd with rerun). Each round runs the baseline and
then every command in turn, each in a fresh process of this interpreter, with the same
environment; a command's ratio is its wall time over the baseline's in the same round, and the
median over the rounds is printed, so that a shared machine's load drifts out. The goals
(issue 21): ``twolink simulate`` on defaults (a 3 s run) <= 1.2x the baseline, every
``twolink SUBCOMMAND --help`` <= 0.3 s, ``twolink reproduce-paper`` <= 2x a default
``twolink simulate``.

The commands run as a user's do, from compiled modules: ``PYTHONDONTWRITEBYTECODE`` is
dropped from their environment, and a first, untimed ``twolink simulate`` writes the
``__pycache__`` (with it set, every run compiles the package's modules again, about 0.1 s).

    python scripts/bench_startup.py [--rounds 5] [--no-paper]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from twolink_mj.cli.commands import COMMANDS

BASELINE = "import mujoco, rerun, numpy"
SIMULATE_GOAL = 1.2  # x the baseline
HELP_GOAL_S = 0.3
PAPER_GOAL = 2.0  # x a default simulate


def wall(argv: list[str], env: dict[str, str]) -> float:
    """Seconds of one run of ``argv`` to its exit; its output is discarded, a failure raises."""
    start = time.perf_counter()
    subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5, help="rounds of every command")
    parser.add_argument(
        "--no-paper", action="store_true", help="leave out reproduce-paper (about 2x simulate)"
    )
    args = parser.parse_args()
    env = dict(os.environ, RERUN_ANALYTICS="0")
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    py = [sys.executable]
    twolink = [*py, "-m", "twolink_mj"]
    with tempfile.TemporaryDirectory() as tmp:
        commands: dict[str, list[str]] = {
            "python -c pass": [*py, "-c", "pass"],
            "twolink simulate": [*twolink, "simulate", "--out", str(Path(tmp) / "sim")],
        }
        if not args.no_paper:
            commands["twolink reproduce-paper"] = [
                *twolink, "reproduce-paper", "--quiet", "--out", str(Path(tmp) / "paper")
            ]  # fmt: skip
        commands["twolink --help"] = [*twolink, "--help"]
        for cmd in COMMANDS:
            commands[f"twolink {cmd.name} --help"] = [*twolink, cmd.name, "--help"]
        wall([*twolink, "simulate", "--out", str(Path(tmp) / "warm")], env)  # page cache, .pyc
        base: list[float] = []
        times: dict[str, list[float]] = {name: [] for name in commands}
        for _ in range(args.rounds):
            base.append(wall([*py, "-c", BASELINE], env))
            for name, argv in commands.items():
                times[name].append(wall(argv, env))
    median = statistics.median
    print(f"{args.rounds} rounds, each command in turn after the baseline; median over rounds")
    print(f"baseline `python -c {BASELINE!r}`: {median(base):.3f} s (min {min(base):.3f} s)")
    print(f"  {'command':34}{'wall [s]':>10}{'min [s]':>9}{'x baseline':>12}")
    ratio = {n: median(t / b for t, b in zip(ts, base, strict=True)) for n, ts in times.items()}
    for name, ts in times.items():
        print(f"  {name:34}{median(ts):10.3f}{min(ts):9.3f}{ratio[name]:12.2f}")
    sim = times["twolink simulate"]
    print(f"twolink simulate: {ratio['twolink simulate']:.2f}x the baseline (goal <= ", end="")
    print(f"{SIMULATE_GOAL:g}x)")
    helps = {n: median(t) for n, t in times.items() if n.endswith("--help")}
    slowest = max(helps, key=lambda n: helps[n])
    print(f"slowest help: {slowest}, {helps[slowest]:.3f} s (goal <= {HELP_GOAL_S:g} s)")
    if not args.no_paper:
        paper = times["twolink reproduce-paper"]
        x = median(p / s for p, s in zip(paper, sim, strict=True))
        print(f"twolink reproduce-paper: {x:.2f}x a default simulate (goal <= {PAPER_GOAL:g}x)")


if __name__ == "__main__":
    main()

"""The subcommands by name, so that ``twolink --help`` lists them without importing them.

Each subcommand's module (named after it, ``-`` as ``_``) brings in what it needs: matplotlib,
CasADi, OSQP, rerun. Importing all of them took 1.2-4 s, for a help text of one line each, so
the top-level parser is built from this table and a command's module is imported only when
that command runs. ``tests/cli/test_commands.py`` checks the table against the modules'
own ``COMMAND``, ``ORDER`` and ``HELP``, so that it cannot drift.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Command:
    """One subcommand: its name, its module in :mod:`twolink_mj.cli` and its one-line help."""

    name: str
    module: str
    help: str


# In the modules' ORDER (then by name), the order `twolink --help` lists them in.
COMMANDS: tuple[Command, ...] = (
    Command(
        "simulate",
        "simulate",
        "run the closed loop and write trajectory.npz, metrics.json, manifest.json and run.rrd",
    ),
    Command(
        "render", "render", "render a saved run folder to video.mp4 (and video.gif), headlessly"
    ),
    Command(
        "view",
        "view",
        "replay a saved run folder in MuJoCo's interactive viewer (needs a display)",
    ),
    Command(
        "reproduce-paper",
        "reproduce_paper",
        "reproduce the paper's Table I and Figs. 4-9, and write errata.md",
    ),
    Command(
        "compare",
        "compare",
        "compare MPC, LQ, computed-torque PD and nonlinear MPC under torque limits "
        "(table, plots, .rrd)",
    ),
    Command(
        "sweep",
        "sweep",
        "robustness sweep: grid or Monte Carlo over plant errors, disturbances, designs, limits",
    ),
)


def find(name: str | None) -> Command | None:
    """The command called ``name``, or None."""
    return next((c for c in COMMANDS if c.name == name), None)

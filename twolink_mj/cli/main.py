"""Entry point of ``twolink``: dispatches to the subcommand modules of this package.

Each subcommand lives in its own module of :mod:`twolink_mj.cli`, named after it (``-`` as
``_``), and defines ``COMMAND`` (its name), ``HELP``, ``ORDER``, ``add_arguments(parser)`` and
``run(args) -> int``. A call naming a subcommand imports only that module, and ``twolink
--help`` none: the others bring in matplotlib, CasADi, OSQP and rerun, seconds that a help text
need not pay. The names and help lines come from :mod:`twolink_mj.cli.commands`.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

import twolink_mj
from twolink_mj import signals
from twolink_mj.cli.argv import attach_negative_values
from twolink_mj.cli.commands import COMMANDS, find
from twolink_mj.errors import Interrupted, SimulationDiverged, TwolinkError, WriteFailed

EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_DIVERGED = 3
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``twolink`` parser; only ``command``'s subparser, if it names one, has its options.

    The other subcommands are listed by name and help line alone, without importing them.
    """
    parser = argparse.ArgumentParser(
        prog="twolink",
        description="MuJoCo testbed for MPC of the two-link arm of Guechi et al. (IC_ASET 2018).",
    )
    parser.add_argument("--version", action="version", version=twolink_mj.__version__)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for cmd in COMMANDS:
        if cmd.name != command:
            sub.add_parser(cmd.name, help=cmd.help)
            continue
        mod = importlib.import_module(f"twolink_mj.cli.{cmd.module}")
        p = sub.add_parser(
            mod.COMMAND,
            help=mod.HELP,
            description=getattr(mod, "DESCRIPTION", mod.HELP),
        )
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run, _parser=p, _tables=getattr(mod, "CONFIG_TABLES", ()))
    return parser


def _subparser(parser: argparse.ArgumentParser, command: str) -> argparse.ArgumentParser:
    assert parser._subparsers is not None
    choices = parser._subparsers._group_actions[0].choices
    assert isinstance(choices, dict)
    return choices[command]


def _interrupted() -> int:
    import signal

    return EXIT_TERMINATED if signals.received() == signal.SIGTERM else EXIT_INTERRUPTED


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``twolink``; returns the exit code.

    0 ok, 1 a file could not be written (``failed: <reason>``), 2 bad input, 3 diverged,
    130 interrupted (Ctrl-C), 143 terminated (SIGTERM).
    """
    signals.install()
    os.environ.setdefault("RERUN_ANALYTICS", "0")
    words = list(sys.argv[1:] if argv is None else argv)
    command = next((w for w in words if not w.startswith("-")), None)
    parser = build_parser(command)
    if find(command) is not None:
        assert command is not None
        words = attach_negative_values(_subparser(parser, command), words)
    args = parser.parse_args(words)
    try:
        args = _with_files(parser, args, words)
        return int(args._run(args) or 0)
    except SimulationDiverged as exc:
        print(f"twolink {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_DIVERGED
    except Interrupted as exc:
        print(f"twolink {args.command}: {exc}", file=sys.stderr)
        return _interrupted()
    except WriteFailed as exc:
        print(f"twolink {args.command}: failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except TwolinkError as exc:
        print(f"twolink {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"twolink {args.command}: interrupted", file=sys.stderr)
        return _interrupted()


def _with_files(
    parser: argparse.ArgumentParser, args: argparse.Namespace, words: list[str]
) -> argparse.Namespace:
    """Parse again over the options of ``--replay`` and ``--config``; flags still win."""
    replay, config = getattr(args, "replay", None), getattr(args, "config", None)
    if replay is None and config is None:
        return args
    from twolink_mj.cli.config_file import apply_defaults, apply_stored, load_replay, load_toml

    if replay is not None:
        apply_stored(args._parser, load_replay(replay), source=f"--replay {replay}")
    if config is not None:
        apply_defaults(
            args._parser, load_toml(config), source=f"config file {str(config)!r}",
            ignore=args._tables,
        )  # fmt: skip
    return parser.parse_args(words)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())

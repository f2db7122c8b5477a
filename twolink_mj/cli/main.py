"""Entry point of ``twolink``: dispatches to the subcommand modules of this package.

Each subcommand lives in its own module of :mod:`twolink_mj.cli`, named after it (``-`` as
``_``), and defines ``COMMAND`` (its name), ``HELP``, ``ORDER``, ``add_arguments(parser)`` and
``run(args) -> int``. A call naming a subcommand imports only that module, and ``twolink
--help`` none: the others bring in matplotlib, CasADi, OSQP and rerun, seconds that a help text
need not pay. The names and help lines come from :mod:`twolink_mj.cli.commands`.
"""

from __future__ import annotations

import argparse
import contextlib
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
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for a reader that went away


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
    130 interrupted (Ctrl-C), 143 terminated (SIGTERM), 141 stdout closed by its reader.

    Called as the program (no ``argv``), it ends the process itself with ``os._exit`` after
    ``view``, and after any command whose viewer window's thread outlived the window: a normal
    exit would hang in Mesa's exit handlers (:func:`twolink_mj.viz.viewer.still_drawing`), and
    after a window it spends about a second tearing down GLX and the interpreter, which
    ``view`` (it writes nothing) need not wait for. Every file is written by then.
    """
    words = list(sys.argv[1:] if argv is None else argv)
    code = _main(words)
    viewer = sys.modules.get("twolink_mj.viz.viewer")
    ending = viewer is not None and (viewer.still_drawing() or _command(words) == "view")
    if argv is None and ending:
        with contextlib.suppress(OSError, ValueError):
            _flush_stdout()
            sys.stderr.flush()
        os._exit(code)
    return code


def _command(words: Sequence[str]) -> str | None:
    """The subcommand's name: the first word that is not an option."""
    return next((w for w in words if not w.startswith("-")), None)


def _main(words: list[str]) -> int:
    signals.install()
    command = _command(words)
    name = command if find(command) is not None else None
    sub: argparse.ArgumentParser | None = None  # whose flags name the library's parameters
    try:
        os.environ.setdefault("RERUN_ANALYTICS", "0")
        # Inside the try: importing a subcommand takes seconds, and a signal then is an
        # interrupt like any other (one line, 130 or 143), not an import's traceback.
        parser = build_parser(command)
        if name is not None:
            sub = _subparser(parser, name)
            words = attach_negative_values(sub, words)
        args = parser.parse_args(words)
        args = _with_files(parser, args, words)
        signals.check()  # a signal that landed in an import's callback was recorded, not raised
        code = int(args._run(args) or 0)
        _flush_stdout()  # here, where a closed pipe can still be answered quietly
        return code
    except SimulationDiverged as exc:
        return _fail(name, f"error: {exc}", EXIT_DIVERGED)
    except Interrupted as exc:
        return _fail(name, str(exc), _interrupted())
    except WriteFailed as exc:
        return _fail(name, f"failed: {exc}", EXIT_FAILED)
    except TwolinkError as exc:
        from twolink_mj.cli.flags import as_flags  # here: --help imports no other cli module

        return _fail(name, f"error: {as_flags(sub, exc)}", EXIT_USAGE)
    except KeyboardInterrupt:
        return _fail(name, "interrupted", _interrupted())
    except BrokenPipeError:
        return _broken_pipe()
    except Exception:
        # A native module that a signal stopped mid-import (mujoco's pybind11 init turns the
        # KeyboardInterrupt into "ImportError: initialization failed") or mid-call.
        if signals.received() is None:
            raise
        return _fail(name, "interrupted", _interrupted())


def _fail(command: str | None, message: str, code: int) -> int:
    """Print ``twolink COMMAND: message`` as the one line on stderr and return ``code``."""
    with signals.recorded_only():  # a second Ctrl-C now must not add a traceback
        prefix = f"twolink {command}" if command else "twolink"
        print(f"{prefix}: {message}", file=sys.stderr)
        try:
            _flush_stdout()
        except BrokenPipeError:
            _broken_pipe()
    return code


def _flush_stdout() -> None:
    if sys.stdout is not None:  # None under contextlib.redirect_stdout(None)
        sys.stdout.flush()


def _broken_pipe() -> int:
    """End quietly when stdout's reader went away (``twolink simulate | head -1``).

    The run is complete on disk (stdout is only written after the commit). Python would report
    the failed flush of stdout at exit as ``Exception ignored``; pointing stdout at
    ``/dev/null`` lets that flush succeed. The exit code is the shell's for SIGPIPE.
    """
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    return EXIT_BROKEN_PIPE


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

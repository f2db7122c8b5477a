"""The command line's one translation of library parameters into its flags.

The library's errors name Python parameters: the one the message is about first
(``move_time = -1 must be > 0``, carried as
:attr:`ConfigError.param <twolink_mj.errors.ConfigError.param>`), and any other in keyword
form with a literal value (``pass overwrite=True``, ``needs executor='dask'``). The command
line knows its flags: :func:`as_flags` finds the option of the subcommand whose ``dest`` is
each parameter and names it instead, so ``twolink simulate --move-time -1`` reads
``--move-time = -1 must be > 0``. Quoted text (a path, a value) is never rewritten.
"""

from __future__ import annotations

import argparse
import re

# Parameters whose option has another name than the parameter.
_DEST = {"axis": "vary", "axes": "vary", "start": "video_start", "end": "video_end"}
_QUOTED = r"(?P<quoted>(?<!\w)'[^']*'|\"[^\"]*\")"
_KEYWORD = r"(?P<keyword>(?<![\w.\-])(?P<name>\w+)=(?P<value>True|'[^']*'|(?![\w'])))"


def flag_of(parser: argparse.ArgumentParser, param: str) -> str | None:
    """The long option of ``parser`` that sets ``param`` (its ``dest``), or None."""
    dest = _DEST.get(param, param)
    for action in parser._actions:
        if action.dest == dest and action.option_strings:
            return max(action.option_strings, key=len)
    return None


def as_flags(parser: argparse.ArgumentParser | None, exc: BaseException) -> str:
    """``exc``'s message with the parameters it names written as the parser's flags.

    ``exc.param`` is replaced where the message first names it (at its start, in most); a
    parameter in keyword form becomes its flag (``overwrite=True``: ``--overwrite``;
    ``executor='dask'``: ``--executor dask``). A name the parser has no option for is kept.
    """
    text = str(exc)
    if parser is None:
        return text
    param = getattr(exc, "param", None)
    flag = None if not param else flag_of(parser, param)
    named = "" if flag is None else rf"|(?P<param>(?<![\w.\[\-]){re.escape(param or '')}(?![\w\[]))"
    pattern = re.compile(_QUOTED + "|" + _KEYWORD + named)
    done = False

    def rewrite(match: re.Match[str]) -> str:
        nonlocal done
        if match.group("keyword"):
            option = flag_of(parser, match.group("name"))
            value = match.group("value")
            if option is None:
                return match.group(0)
            if value in ("True", ""):  # a switch, or the option named without a value
                return option
            return f"{option} {value.strip(chr(39))}"
        if match.groupdict().get("param") and not done:
            done = True
            return str(flag)
        return match.group(0)

    return pattern.sub(rewrite, text)

"""The command line's words before argparse reads them: negative values without ``=``.

argparse takes any word that starts with ``-`` for an option unless it is a plain negative
number (``-1``, ``-.5``), so ``--q0 -1,1`` and ``--qd -pi/2,pi/2`` fail with "expected one
argument". :func:`attach_negative_values` rewrites such a value so that argparse reads it as a
value: ``--q0 -1,1`` becomes ``--q0=-1,1`` for an option of one value, and a value of an
option of several (``--gains``) gets a leading space, which the number parsers strip.
Only words that look like a number (a digit, ``.digit``, ``pi`` or ``inf`` after the ``-``)
and are not themselves an option of the parser are touched.
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Sequence

_NEGATIVE = re.compile(r"^-(\d|\.\d|pi|π|inf)", re.IGNORECASE)


def looks_negative(word: str) -> bool:
    """True for ``-1``, ``-1,1``, ``-pi/2,pi/2``, ``-.5``, ``-inf``; False for ``-o``, ``--x``."""
    return bool(_NEGATIVE.match(word))


def attach_negative_values(parser: argparse.ArgumentParser, words: Sequence[str]) -> list[str]:
    """``words`` with every negative value that follows an option of ``parser`` made readable.

    Args:
        parser: the parser that will read ``words`` (the subcommand's, with its options).
        words: the command line after the program name.

    Returns:
        A new list; ``words`` itself is left alone.
    """
    takes: dict[str, argparse.Action] = {}
    for action in parser._actions:
        if action.option_strings and action.nargs != 0:
            for opt in action.option_strings:
                takes[opt] = action
    out: list[str] = []
    current: argparse.Action | None = None
    for i, word in enumerate(words):
        if word == "--":  # what follows is positional, whatever it looks like
            return out + list(words[i:])
        if current is not None and looks_negative(word) and word.split("=")[0] not in takes:
            if current.nargs is None or current.nargs == "?":
                out[-1] = f"{out[-1]}={word}"
                current = None
            else:
                out.append(f" {word}")
            continue
        if word.startswith("-") and "=" not in word and _resolve(word, takes) is not None:
            current = _resolve(word, takes)
        elif current is not None and current.nargs in (None, "?") or word.startswith("-"):
            current = None
        out.append(word)
    return out


def _resolve(word: str, takes: dict[str, argparse.Action]) -> argparse.Action | None:
    """The value-taking option ``word`` names, exactly or as argparse's unique ``--`` prefix."""
    if word in takes:
        return takes[word]
    if not word.startswith("--"):
        return None
    found = {id(a): a for opt, a in takes.items() if opt.startswith(word)}
    return next(iter(found.values())) if len(found) == 1 else None

"""The command line's typed argument converters, in one place (``type=`` of ``add_argument``).

Each takes the text of one option and returns its value, or raises
:class:`argparse.ArgumentTypeError`, which argparse prints as ``argument --flag: message``. This
module imports neither numpy nor MuJoCo, so that a parser (and ``--help``) stays cheap.
"""

from __future__ import annotations

import argparse
import math
import re

_EXPR = re.compile(r"^[0-9eE.+\-*/() pi]+$")


def number(text: str) -> float:
    """A float, or an expression of numbers and ``pi`` such as ``pi/2`` or ``-3*pi/4``."""
    s = text.strip()
    try:
        return float(s)
    except ValueError:
        pass
    if not _EXPR.match(s) or "**" in s:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number or an expression of pi")
    try:
        value = eval(s.replace("pi", repr(math.pi)), {"__builtins__": {}}, {})  # noqa: S307
    except Exception as exc:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a number or an expression of pi"
        ) from exc
    return float(value)


def numbers(text: str) -> tuple[float, ...]:
    """One value or two, comma-separated: ``4`` or ``4,8`` or ``pi/2,-pi/2``."""
    parts = [p for p in text.split(",")]
    if len(parts) not in (1, 2) or any(not p.strip() for p in parts):
        raise argparse.ArgumentTypeError(f"{text!r}: give one value, or two separated by a comma")
    return tuple(number(p) for p in parts)


def non_negative_number(text: str) -> float:
    """A number (or expression of pi) >= 0, finite."""
    x = number(text)
    if not (math.isfinite(x) and x >= 0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number >= 0")
    return x


def _whole(text: str, low: int) -> int:
    try:
        n = int(text.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number >= {low}") from None
    if n < low:
        raise argparse.ArgumentTypeError(f"{text!r} must be a whole number >= {low}")
    return n


def whole(text: str) -> int:
    """A whole number >= 1 (a count of steps, samples, workers)."""
    return _whole(text, 1)


def count(text: str) -> int:
    """A whole number >= 0 (a seed: numpy's generators take no negative seed; a count)."""
    return _whole(text, 0)


def periods(text: str) -> int:
    """A whole number of control periods >= 0."""
    try:
        n = int(text.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a whole number of control periods (0, 1, 2, ...)"
        ) from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0 control periods")
    return n


def names(text: str) -> list[str]:
    """A comma-separated list, blanks dropped: ``50, none`` is ``["50", "none"]``."""
    return [t.strip() for t in text.split(",") if t.strip()]

"""Checks shared by every entry point, one helper per kind of check.

Each helper returns the value in its checked type or raises
:class:`~twolink_mj.errors.ConfigError` whose message starts with ``name`` and whose ``param``
is ``name``, so that the command line can name its flag instead (MuJoCo's
``python/mujoco/rollout.py`` checks its arguments the same way, one ``_check_*`` per kind).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence
from typing import TypeVar

from twolink_mj.errors import ConfigError

T = TypeVar("T")


def finite(name: str, value: float) -> float:
    """Return ``value`` as a float, or raise ConfigError if it is NaN or infinite."""
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} = {value!r} is not a number", param=name) from exc
    if not math.isfinite(x):
        raise ConfigError(f"{name} = {x} is not finite; give a finite real number", param=name)
    return x


def positive(name: str, value: float) -> float:
    """Return ``value`` as a float, or raise ConfigError unless it is finite and > 0."""
    x = finite(name, value)
    if x <= 0.0:
        raise ConfigError(f"{name} = {x:g} must be > 0", param=name)
    return x


def non_negative(name: str, value: float) -> float:
    """Return ``value`` as a float, or raise ConfigError unless it is finite and >= 0."""
    x = finite(name, value)
    if x < 0.0:
        raise ConfigError(f"{name} = {x:g} must be >= 0", param=name)
    return x


def whole(name: str, value: float, low: int = 1, *, of: str = "") -> int:
    """Return ``value`` as an int, or raise ConfigError unless it is a whole number >= ``low``.

    An integral float (``2.0``) is accepted; a bool, a fraction, NaN or text is not.

    Args:
        name: the parameter, as the message names it.
        value: the value to check.
        low: the smallest valid value.
        of: what is counted, for the message (``"periods"``: "a whole number of periods").
    """
    counted = f"a whole number of {of}" if of else "a whole number"
    try:
        n = int(value)
        ok = not isinstance(value, bool) and n == value
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok or n < low:
        raise ConfigError(f"{name} = {value!r} must be {counted} >= {low}", param=name)
    return n


def one_of(name: str, value: T, valid: Collection[T]) -> T:
    """Return ``value``, or raise ConfigError listing ``valid`` unless it is one of them."""
    if value not in valid:
        raise ConfigError(f"{name} = {value!r}; valid: {valid}", param=name)
    return value


def pair(name: str, value: float | Sequence[float]) -> tuple[float, float]:
    """Return a finite pair; a scalar is used for both joints.

    Raises:
        ConfigError: if there are not one or two finite numbers.
    """
    import numpy as np  # here: the checks above serve --help, which imports no numpy

    arr = np.atleast_1d(np.asarray(value, dtype=object))
    if arr.ndim != 1 or arr.size not in (1, 2):
        raise ConfigError(f"{name} = {value!r}: give one value or two (one per joint)", param=name)
    items = [finite(f"{name}[{i}]", v) for i, v in enumerate(arr)]
    if len(items) == 1:
        items = items * 2
    return items[0], items[1]

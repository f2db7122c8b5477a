"""Checks shared by every entry point: finite numbers, positive values, vectors of two."""

from __future__ import annotations

import math
from collections.abc import Sequence

from twolink_mj.errors import ConfigError


def finite(name: str, value: float) -> float:
    """Return ``value`` as a float, or raise ConfigError if it is NaN or infinite."""
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} = {value!r} is not a number") from exc
    if not math.isfinite(x):
        raise ConfigError(f"{name} = {x} is not finite; give a finite real number")
    return x


def positive(name: str, value: float) -> float:
    """Return ``value`` as a float, or raise ConfigError unless it is finite and > 0."""
    x = finite(name, value)
    if x <= 0.0:
        raise ConfigError(f"{name} = {x:g} must be > 0")
    return x


def non_negative(name: str, value: float) -> float:
    """Return ``value`` as a float, or raise ConfigError unless it is finite and >= 0."""
    x = finite(name, value)
    if x < 0.0:
        raise ConfigError(f"{name} = {x:g} must be >= 0")
    return x


def pair(name: str, value: float | Sequence[float]) -> tuple[float, float]:
    """Return a finite pair; a scalar is used for both joints.

    Raises:
        ConfigError: if there are not one or two finite numbers.
    """
    import numpy as np  # here: the checks above serve --help, which imports no numpy

    arr = np.atleast_1d(np.asarray(value, dtype=object))
    if arr.ndim != 1 or arr.size not in (1, 2):
        raise ConfigError(f"{name} = {value!r}: give one value or two (one per joint)")
    items = [finite(f"{name}[{i}]", v) for i, v in enumerate(arr)]
    if len(items) == 1:
        items = items * 2
    return items[0], items[1]

"""Choosing from the catalogue: names checked against it, and torque limits from text."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from twolink_mj.errors import ConfigError

if TYPE_CHECKING:
    from twolink_mj.plant.torque_box import TorqueLimits


def parse_limits(values: Sequence[str | float | None]) -> tuple[TorqueLimits | None, ...]:
    """Limits from numbers [N m] or ``"none"``; both joints get the same limit.

    Raises:
        ConfigError: on a value that is neither ``"none"`` nor a positive number.
    """
    from twolink_mj.plant.torque_box import TorqueLimits  # MuJoCo: not for --help

    out: list[TorqueLimits | None] = []
    for v in values:
        if v is None or (isinstance(v, str) and v.strip().lower() == "none"):
            out.append(None)
            continue
        try:
            x = float(v)
        except ValueError:
            raise ConfigError(f"torque limit {v!r}: give a number of N m > 0, or 'none'") from None
        out.append(TorqueLimits((x, x)))
    if not out:
        raise ConfigError("give at least one torque limit")
    return tuple(out)


def select(names: Sequence[str], registry: Mapping[str, object], what: str) -> tuple[str, ...]:
    """Names checked against a registry, order kept, duplicates dropped.

    Raises:
        ConfigError: naming an unknown entry and the valid ones.
    """
    unknown = [n for n in names if n not in registry]
    if unknown:
        raise ConfigError(f"unknown {what} {unknown}; valid: {list(registry)}")
    if not names:
        raise ConfigError(f"give at least one {what}; valid: {list(registry)}")
    return tuple(dict.fromkeys(names))

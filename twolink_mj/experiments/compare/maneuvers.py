"""The comparison's point-to-point moves, read from ``maneuvers.toml`` (data, not code).

A ``twolink compare --config`` file may add its own under ``[maneuvers.NAME]``.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping
from importlib import resources
from typing import Any

from twolink_mj.errors import ConfigError
from twolink_mj.validate import pair

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


@dataclasses.dataclass(frozen=True)
class Maneuver:
    """A point-to-point move.

    Attributes:
        name: short name for tables and recordings.
        q0: initial angles [rad], (2,).
        q_target: desired angles θd [rad], (2,).
        description: one line for the README and --help.
    """

    name: str
    q0: tuple[float, float]
    q_target: tuple[float, float]
    description: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "q0", pair("q0", self.q0))
        object.__setattr__(self, "q_target", pair("q_target", self.q_target))
        if any(a == b for a, b in zip(self.q0, self.q_target, strict=True)):
            raise ConfigError(
                f"maneuver {self.name!r}: each joint must move (q0 = {self.q0}, "
                f"qd = {self.q_target}); a zero step has no settling time or overshoot"
            )


def maneuvers_from(tables: Mapping[str, Any], *, source: str) -> dict[str, Maneuver]:
    """Maneuvers from TOML tables ``{name: {q0 = [..], q_target = [..], description = ".."}}``.

    Raises:
        ConfigError: naming the maneuver, the key and the source.
    """
    out: dict[str, Maneuver] = {}
    for name, table in tables.items():
        if not isinstance(table, Mapping):
            raise ConfigError(f"{source}: maneuver {name!r} must be a table with q0 and q_target")
        unknown = sorted(set(table) - {"q0", "q_target", "description"})
        missing = sorted({"q0", "q_target"} - set(table))
        if unknown or missing:
            raise ConfigError(
                f"{source}: maneuver {name!r}: unknown keys {unknown}, missing keys {missing}; "
                "give q0 and q_target [rad] (and optionally description)"
            )
        try:
            out[name] = Maneuver(
                name,
                tuple(table["q0"]),
                tuple(table["q_target"]),
                str(table.get("description", "")),
            )
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{source}: maneuver {name!r}: {exc}") from exc
    return out


def _builtin() -> dict[str, Maneuver]:
    text = resources.files(__package__).joinpath("maneuvers.toml").read_text()
    return maneuvers_from(tomllib.loads(text), source="maneuvers.toml")


MANEUVERS: dict[str, Maneuver] = _builtin()

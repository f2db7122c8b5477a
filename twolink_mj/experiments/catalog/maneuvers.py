"""The comparison's tasks, read from data files: moves and tracking tasks.

Point-to-point moves are in ``maneuvers.toml``, tracking tasks (a moving reference each) in
``tracking_tasks.toml``. A ``twolink compare --config`` file may add its own under
``[maneuvers.NAME]``, with ``q0``/``q_target`` or with a ``reference`` table.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from twolink_mj.control.reference import Reference, reference_from_dict, start_state
from twolink_mj.errors import ConfigError
from twolink_mj.experiments.catalog.menu import MANEUVERS_FILE, TRACKING_TASKS_FILE, task_tables
from twolink_mj.plant.params import ArmParams
from twolink_mj.validate import pair


@dataclasses.dataclass(frozen=True)
class Maneuver:
    """A point-to-point move.

    Attributes:
        name: short name for tables and recordings.
        q0: initial angles [rad], (2,).
        q_target: desired angles θd [rad], (2,); for a tracking task, θd(0).
        description: one line for the README and --help.
        reference: a tracking task's reference, as the keywords of its class (``kind``
            included); a tip path's link lengths come from :meth:`reference_for`'s model.
            None for a point-to-point move.
    """

    name: str
    q0: tuple[float, float]
    q_target: tuple[float, float]
    description: str = ""
    reference: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "q0", pair("q0", self.q0))
        object.__setattr__(self, "q_target", pair("q_target", self.q_target))
        if self.reference is None and any(
            a == b for a, b in zip(self.q0, self.q_target, strict=True)
        ):
            raise ConfigError(
                f"maneuver {self.name!r}: each joint must move (q0 = {self.q0}, "
                f"qd = {self.q_target}); a zero step has no settling time or overshoot"
            )

    @property
    def tracking(self) -> bool:
        """True for a tracking task (a moving reference)."""
        return self.reference is not None

    def reference_for(self, params: ArmParams) -> Reference:
        """The task's reference, a tip path on the links of ``params``.

        Raises:
            ConfigError: a point-to-point move, or a bad or unreachable reference.
        """
        if self.reference is None:
            raise ConfigError(f"maneuver {self.name!r} is a set point, not a tracking task")
        spec = dict(self.reference)
        if spec.get("kind") in ("line", "circle"):
            spec.setdefault("lengths", (params.l1, params.l2))
        return reference_from_dict(spec)


def maneuvers_from(tables: Mapping[str, Any], *, source: str) -> dict[str, Maneuver]:
    """Maneuvers from TOML tables ``{name: {q0 = [..], q_target = [..], description = ".."}}``.

    Raises:
        ConfigError: naming the maneuver, the key and the source.
    """
    out: dict[str, Maneuver] = {}
    for name, table in tables.items():
        if not isinstance(table, Mapping):
            raise ConfigError(f"{source}: maneuver {name!r} must be a table with q0 and q_target")
        if "reference" in table:
            out[name] = _tracking_task(name, table, source=source)
            continue
        unknown = sorted(set(table) - {"q0", "q_target", "description"})
        missing = sorted({"q0", "q_target"} - set(table))
        if unknown or missing:
            raise ConfigError(
                f"{source}: maneuver {name!r}: unknown keys {unknown}, missing keys {missing}; "
                "give q0 and q_target [rad] (and optionally description), or a reference table"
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


def _tracking_task(name: str, table: Mapping[str, Any], *, source: str) -> Maneuver:
    """A tracking task from ``{reference = {kind = .., ..}, description = ".."}``."""
    unknown = sorted(set(table) - {"reference", "description"})
    spec = table["reference"]
    if unknown or not isinstance(spec, Mapping):
        raise ConfigError(
            f"{source}: tracking task {name!r}: unknown keys {unknown}; give a reference "
            "table (kind = 'sine' | 'quintic' | ..., and its parameters) and a description"
        )
    try:
        # Checked now on the nominal lengths (1 m each): a bad task fails before any run.
        ref = reference_from_dict({**spec, **_lengths(spec)})
    except ConfigError as exc:
        raise ConfigError(f"{source}: tracking task {name!r}: {exc}") from exc
    q0, _ = start_state(ref)
    return Maneuver(name, q0, q0, str(table.get("description", "")), reference=dict(spec))


def _lengths(spec: Mapping[str, Any]) -> dict[str, Any]:
    return {"lengths": (1.0, 1.0)} if spec.get("kind") in ("line", "circle") else {}


def _builtin(name: str) -> dict[str, Maneuver]:
    return maneuvers_from(task_tables(name), source=name)


MANEUVERS: dict[str, Maneuver] = _builtin(MANEUVERS_FILE)
TRACKING_TASKS: dict[str, Maneuver] = _builtin(TRACKING_TASKS_FILE)

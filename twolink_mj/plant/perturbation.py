"""Plant perturbations: the MJCF edited through :class:`mujoco.MjSpec`, the controller unchanged.

A :class:`PlantPerturbation` is a set of ``KEY=value`` edits (:data:`PLANT_KEYS`: masses, a
payload, lengths, damping, friction, armature, actuator gain, gravity, friction impedance),
each made on the MJCF's spec; the controller keeps the nominal model of the unedited file. The
keys' units, ranges and meaning are in ``docs/simulation.md`` ("Plant perturbations").
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING

from twolink_mj.errors import ConfigError

if TYPE_CHECKING:
    import mujoco


@dataclasses.dataclass(frozen=True)
class PlantKey:
    """One perturbation key.

    Attributes:
        name: the key.
        unit: its unit, as ``--help`` prints it.
        low: smallest valid value.
        high: largest valid value.
        low_open: True if ``low`` itself is not valid (a mass or length must be > 0).
        meaning: one line.
    """

    name: str
    unit: str
    low: float
    high: float
    low_open: bool
    meaning: str

    def check(self, value: float) -> float:
        """``value`` as a float if it is in range, else a ConfigError saying what is valid."""
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"plant key {self.name} = {value!r} is not a number") from None
        if not self.contains(x):
            raise ConfigError(f"plant key {self.name} = {value!r} {self.out_of_range()}")
        return x

    def contains(self, x: float) -> bool:
        """Whether ``x`` is finite and in the key's range."""
        below = x <= self.low if self.low_open else x < self.low
        return math.isfinite(x) and not below and x <= self.high

    def out_of_range(self) -> str:
        """The end of a message on a value out of range: the range, the unit, the meaning."""
        return f"is out of range: valid is {self.range_text()} [{self.unit}] ({self.meaning})"

    def range_text(self) -> str:
        """``(0, 100]``, ``[0, 1000]`` or ``[0.707107, inf)``."""
        open_ = "(" if self.low_open or self.low == -math.inf else "["
        close = ")" if self.high == math.inf else "]"
        return f"{open_}{self.low:g}, {self.high:g}{close}"

    def help_line(self, widths: tuple[int, int] = (10, 14)) -> str:
        """The key's line of ``--help``: name, range, unit, meaning, in columns ``widths``."""
        name, interval = f"{self.name:{widths[0]}s}", f"{self.range_text():{widths[1]}s}"
        return f"  {name} {interval} [{self.unit}]  {self.meaning}"


def _keys() -> dict[str, PlantKey]:
    keys = [
        PlantKey("payload", "kg", 0.0, 100.0, False, "point mass added at the tip"),
        PlantKey("gravity", "m/s^2", 0.0, 100.0, False, "the plant's g, pointing down"),
        PlantKey(
            "friction_impedance", "-", 1e-4, 0.9999, False,
            "impedance d of the soft friction constraint, both joints (MuJoCo's default 0.9 "
            "creeps at mrad/s; 0.9999 sticks)",
        ),
    ]  # fmt: skip
    for j, where in ((1, "elbow"), (2, "tip")):
        keys.append(PlantKey(f"mass{j}", "kg", 0.0, 100.0, True, f"point mass at the {where}"))
    for j in (1, 2):
        keys += [
            PlantKey(f"length{j}", "m", 0.0, 10.0, True, f"length of link {j}"),
            PlantKey(f"damping{j}", "N m s/rad", 0.0, 1e3, False, f"viscous damping of joint {j}"),
            PlantKey(
                f"friction{j}",
                "N m",
                0.0,
                1e3,
                False,
                f"Coulomb friction of joint {j}, MuJoCo's soft frictionloss: inside the dead "
                "band the arm creeps at 1-5 mrad/s (see friction_impedance)",
            ),
            PlantKey(f"armature{j}", "kg m^2", 0.0, 100.0, False, f"rotor inertia of joint {j}"),
            PlantKey(
                f"gain{j}", "relative", -0.99, 10.0, False, f"actuator {j} applies (1 + gain) τ"
            ),
        ]
    order = ["mass1", "mass2", "payload", "length1", "length2"]
    order += [f"{k}{j}" for k in ("damping", "friction", "armature", "gain") for j in (1, 2)]
    order += ["gravity", "friction_impedance"]
    by_name = {k.name: k for k in keys}
    return {name: by_name[name] for name in order}


PLANT_KEYS: dict[str, PlantKey] = _keys()


def keys_help(
    keys: Mapping[str, PlantKey] | None = None, widths: tuple[int, int] = (10, 14)
) -> str:
    """The keys (default ``PLANT_KEYS``) with unit and range, one per line, for ``--help``."""
    return "\n".join(k.help_line(widths) for k in (keys or PLANT_KEYS).values())


@dataclasses.dataclass(frozen=True)
class PlantPerturbation:
    """Edits of the plant, by key (see the module docstring); empty means the MJCF as it is.

    Attributes:
        values: (key, value) pairs in ``PLANT_KEYS`` order, each checked.
    """

    values: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        seen: dict[str, float] = {}
        for key, value in self.values:
            if key not in PLANT_KEYS:
                raise ConfigError(f"unknown plant key {key!r}; valid keys: {', '.join(PLANT_KEYS)}")
            if key in seen:
                raise ConfigError(f"plant key {key} is given twice")
            seen[key] = PLANT_KEYS[key].check(value)
        ordered = tuple((k, seen[k]) for k in PLANT_KEYS if k in seen)
        object.__setattr__(self, "values", ordered)

    @classmethod
    def of(cls, values: Mapping[str, float] | Iterable[tuple[str, float]]) -> PlantPerturbation:
        """From a mapping or (key, value) pairs."""
        items = values.items() if isinstance(values, Mapping) else values
        return cls(tuple((str(k), v) for k, v in items))

    @classmethod
    def parse(cls, text: str) -> PlantPerturbation:
        """From ``"mass2=1.5,friction1=0.5"`` (the CLI's ``--plant``); empty text: no edit."""
        pairs = []
        for item in (p.strip() for p in text.split(",")):
            if not item:
                continue
            key, sep, value = item.partition("=")
            if not sep or not key.strip() or not value.strip():
                raise ConfigError(
                    f"plant edit {item!r} must be KEY=VALUE, e.g. mass2=1.5; "
                    f"valid keys: {', '.join(PLANT_KEYS)}"
                )
            try:
                number = float(value)
            except ValueError:
                raise ConfigError(
                    f"plant key {key.strip()} = {value.strip()!r} is not a number"
                ) from None
            pairs.append((key.strip(), number))
        return cls(tuple(pairs))

    def as_dict(self) -> dict[str, float]:
        """{key: value}, JSON-ready."""
        return dict(self.values)

    def get(self, key: str) -> float | None:
        """The value of ``key``, or None if it is not edited."""
        return dict(self.values).get(key)

    def __bool__(self) -> bool:
        return bool(self.values)

    def text(self) -> str:
        """``mass2=1.5,friction1=0.5``: the form :meth:`parse` reads."""
        return ",".join(f"{k}={v:g}" for k, v in self.values)

    def apply(self, spec: mujoco.MjSpec) -> mujoco.MjSpec:
        """A copy of the plant's spec with the edits made (``gravity`` included).

        Raises:
            ConfigError: if the spec is not the two-link arm these keys edit.
        """
        # numpy here, not at the top: the keys and their parsing serve --help, which has none.
        import numpy as np

        spec = spec.copy()
        if not self.values:
            return spec
        values = dict(self.values)
        links = [b for b in spec.bodies if b.name != "world"]
        if len(links) != 2 or len(spec.joints) != 2 or len(spec.actuators) != 2:
            raise ConfigError(
                "plant perturbations need the two-link arm (2 bodies, joints, motors)"
            )
        for j, link in enumerate(links, start=1):
            length = values.get(f"length{j}")
            if length is not None:
                _stretch(link, links[j] if j == 1 else None, length)
            mass = values.get(f"mass{j}")
            if mass is not None:
                link.mass = mass
        if "payload" in values:
            links[1].mass = links[1].mass + values["payload"]
        for j, joint in enumerate(spec.joints, start=1):
            if f"damping{j}" in values:
                joint.damping = [values[f"damping{j}"], 0.0, 0.0]
            if f"friction{j}" in values:
                joint.frictionloss = values[f"friction{j}"]
            if f"armature{j}" in values:
                joint.armature = values[f"armature{j}"]
            if "friction_impedance" in values:
                imp = np.array(joint.solimp_friction, dtype=float)
                imp[0:2] = values["friction_impedance"]
                joint.solimp_friction = imp.tolist()
        for j, act in enumerate(spec.actuators, start=1):
            gain = values.get(f"gain{j}")
            if gain is not None:
                factor = 1.0 + gain
                gear = np.array(act.gear, dtype=float)
                gear[0] *= factor
                act.gear = gear.tolist()
        if "gravity" in values:
            spec.option.gravity = [0.0, 0.0, -values["gravity"]]
        return spec


def _stretch(link: mujoco.MjsBody, child: mujoco.MjsBody | None, length: float) -> None:
    """Scale everything along ``link``'s axis (its point mass, geoms, sites, child) to ``length``.

    The link's length is the distance to its point mass (``ipos``), as :class:`ArmParams` reads
    it; every z along the link is scaled by the same factor.
    """
    import numpy as np

    old = float(np.linalg.norm(link.ipos))
    if old <= 0:
        raise ConfigError(f"link {link.name!r} has its point mass at its joint; cannot stretch it")
    k = length / old
    link.ipos = (np.asarray(link.ipos) * k).tolist()
    if child is not None:
        child.pos = (np.asarray(child.pos) * k).tolist()
    for geom in link.geoms:
        geom.pos = (np.asarray(geom.pos) * k).tolist()
        fromto = np.asarray(geom.fromto, dtype=float)
        if np.all(np.isfinite(fromto)):
            geom.fromto = (fromto * k).tolist()
    for site in link.sites:
        site.pos = (np.asarray(site.pos) * k).tolist()

"""What a sweep varies: its keys, their axes (grids and distributions), and the sample table.

A sweep varies any of ``SWEEP_KEYS``:

* every plant key of :data:`twolink_mj.plant.perturbation.PLANT_KEYS` (``mass2``, ``payload``,
  ``friction1``, ``gravity``, ...);
* the disturbances ``delay`` [control periods], ``q_noise`` [rad], ``qdot_noise`` [rad/s],
  ``quantization`` [rad];
* the maneuver: ``q0_1``, ``q0_2`` (initial angles) and ``qd_1``, ``qd_2`` (targets) [rad];
* the design: ``w0`` [rad/s] and ``zeta`` of the paper's one-step design; ``mpc_q_e``,
  ``mpc_q_d``, ``mpc_r`` of the N-step MPC's weights;
* ``tau_max`` [N m], the torque limit of both joints (plant and controller).

An axis is ``KEY=a:b:n`` (a grid of n values from a to b), ``KEY=uniform(a,b)`` or
``KEY=normal(mu,sigma)`` (Monte Carlo, ``samples`` draws with ``seed``), or ``KEY=v1,v2,...``
(listed values); normal draws are clipped to the key's valid range. The sample table is the
product of the grid axes, times the Monte Carlo draws when there are any: G grid points × N
draws, the same N draws at every grid point (common random numbers: a difference between grid
points is the grid keys' effect, not sampling noise). ``delay`` is a whole
number: a uniform draw of it is an integer in [a, b], a normal one is rounded.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
from collections.abc import Sequence

import numpy as np

from twolink_mj.errors import ConfigError
from twolink_mj.plant.perturbation import PLANT_KEYS


@dataclasses.dataclass(frozen=True)
class SweepKey:
    """A key a sweep can vary: its unit, valid range and meaning."""

    name: str
    unit: str
    low: float
    high: float
    meaning: str
    integer: bool = False
    low_open: bool = False

    def range_text(self) -> str:
        """``(0, 100]`` or ``[0, 1000]``."""
        return f"{'(' if self.low_open else '['}{self.low:g}, {self.high:g}]"

    def check(self, value: float) -> float:
        """``value`` if it is valid for this key, else a ConfigError saying what is."""
        below = value <= self.low if self.low_open else value < self.low
        if not math.isfinite(value) or below or value > self.high:
            interval = self.range_text()
            raise ConfigError(
                f"{self.name} = {value:g} is out of range: valid is {interval} [{self.unit}] "
                f"({self.meaning})"
            )
        if self.integer and value != int(value):
            raise ConfigError(f"{self.name} = {value:g} must be a whole number ({self.meaning})")
        return value


def _keys() -> dict[str, SweepKey]:
    keys = [
        SweepKey(k.name, k.unit, k.low, k.high, k.meaning, low_open=k.low_open)
        for k in PLANT_KEYS.values()
    ]
    keys += [
        SweepKey("delay", "control periods", 0, 1000, "measuring-to-applying delay", True),
        SweepKey("q_noise", "rad", 0.0, 1.0, "std of the noise on the measured angles"),
        SweepKey("qdot_noise", "rad/s", 0.0, 10.0, "std of the noise on the measured rates"),
        SweepKey("quantization", "rad", 0.0, 0.1, "encoder resolution of the angles"),
        SweepKey("q0_1", "rad", -10.0, 10.0, "initial angle of joint 1"),
        SweepKey("q0_2", "rad", -10.0, 10.0, "initial angle of joint 2"),
        SweepKey("qd_1", "rad", -10.0, 10.0, "target angle of joint 1"),
        SweepKey("qd_2", "rad", -10.0, 10.0, "target angle of joint 2"),
        SweepKey("w0", "rad/s", 0.0, 1e3, "natural frequency of the one-step design", False, True),
        SweepKey("zeta", "-", 0.0, 10.0, "damping ratio of the one-step design", False, True),
        SweepKey("mpc_q_e", "1/rad^2", 0.0, 1e6, "N-step MPC weight of the angle error"),
        SweepKey("mpc_q_d", "s^2/rad^2", 0.0, 1e6, "N-step MPC weight of the rate error"),
        SweepKey("mpc_r", "s^4/rad^2", 0.0, 1e6, "N-step MPC weight of v", False, True),
        SweepKey("tau_max", "N m", 0.0, 1e5, "torque limit of both joints", False, True),
    ]
    return {k.name: k for k in keys}


SWEEP_KEYS: dict[str, SweepKey] = _keys()


def keys_help() -> str:
    """One line per key with its valid range and unit, for ``--help``."""
    return "\n".join(
        f"  {k.name:13s} {k.range_text():15s} [{k.unit}]  {k.meaning}"
        + ("; whole numbers" if k.integer else "")
        for k in SWEEP_KEYS.values()
    )


@dataclasses.dataclass(frozen=True)
class Axis:
    """One varied key.

    Attributes:
        key: the key, in ``SWEEP_KEYS``.
        kind: ``"grid"`` (values given) or ``"uniform"`` / ``"normal"`` (drawn).
        values: the grid's values, or the distribution's two parameters.
    """

    key: str
    kind: str
    values: tuple[float, ...]

    def text(self) -> str:
        """The form :func:`parse_axis` reads."""
        if self.kind == "grid":
            return f"{self.key}=" + ",".join(repr(v) for v in self.values)
        a, b = self.values
        return f"{self.key}={self.kind}({a!r},{b!r})"


_DIST = re.compile(r"^(uniform|normal)\(\s*([^,]+?)\s*,\s*([^,]+?)\s*\)$")


def _number(key: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ConfigError(f"--vary {key}: {text!r} is not a number") from None


def parse_axis(text: str) -> Axis:
    """``KEY=a:b:n``, ``KEY=v1,v2``, ``KEY=uniform(a,b)`` or ``KEY=normal(mu,sigma)``.

    Raises:
        ConfigError: naming the key or value and what would be valid.
    """
    usage = "KEY=a:b:n (grid), KEY=v1,v2,... , KEY=uniform(a,b) or KEY=normal(mu,sigma)"
    key, sep, spec = (s.strip() for s in text.partition("="))
    if not sep or not key or not spec:
        raise ConfigError(f"--vary {text!r} must be {usage}")
    if key not in SWEEP_KEYS:
        raise ConfigError(f"--vary: unknown key {key!r}; valid keys: {', '.join(SWEEP_KEYS)}")
    info = SWEEP_KEYS[key]
    match = _DIST.match(spec)
    if match:
        kind = match.group(1)
        a, b = _number(key, match.group(2)), _number(key, match.group(3))
        if kind == "uniform":
            if not a < b:
                raise ConfigError(f"--vary {key}=uniform({a:g},{b:g}): needs a < b")
            info.check(a)
            info.check(b)
        elif not (math.isfinite(a) and math.isfinite(b) and b > 0):
            raise ConfigError(
                f"--vary {key}=normal({a:g},{b:g}): needs a finite mean and sigma > 0"
            )
        return Axis(key, kind, (a, b))
    if spec.count(":") == 2:
        a_text, b_text, n_text = spec.split(":")
        a, b = _number(key, a_text), _number(key, b_text)
        try:
            n = int(n_text)
        except ValueError:
            raise ConfigError(
                f"--vary {key}={spec}: n = {n_text!r} must be a whole number"
            ) from None
        if n < 1 or (n == 1 and a != b):
            raise ConfigError(f"--vary {key}={spec}: n = {n} must be >= 2 (or 1 with a = b)")
        values = tuple(float(v) for v in np.linspace(a, b, n))
    else:
        values = tuple(_number(key, v) for v in spec.split(","))
    for v in values:
        info.check(v)
    if len(set(values)) != len(values):
        raise ConfigError(f"--vary {key}={spec}: the values repeat")
    return Axis(key, "grid", values)


def sample_table(
    axes: Sequence[Axis], *, samples: int, seed: int
) -> tuple[tuple[str, ...], np.ndarray]:
    """The sweep's samples: (keys, values) with one row per sample.

    Args:
        axes: the varied keys, each once.
        samples: Monte Carlo draws per grid point (ignored without a distribution axis).
        seed: seed of the draws.

    Returns:
        The keys (grid axes first, in the given order, then the drawn ones) and a float array
        (n_samples, n_keys).

    Raises:
        ConfigError: a key is varied twice, or ``samples`` < 1 with a distribution axis.
    """
    names = [a.key for a in axes]
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise ConfigError(f"--vary: key(s) {', '.join(twice)} given more than once")
    grid = [a for a in axes if a.kind == "grid"]
    drawn = [a for a in axes if a.kind != "grid"]
    combos = list(itertools.product(*(a.values for a in grid)))
    points = np.array(combos, dtype=float).reshape(len(combos), len(grid))
    if not drawn:
        return tuple(a.key for a in grid), points
    if int(samples) != samples or samples < 1:
        raise ConfigError(f"--samples = {samples!r} must be a whole number >= 1")
    rng = np.random.default_rng(seed)
    total = int(samples)
    columns = []
    for axis in drawn:
        a, b = axis.values
        info = SWEEP_KEYS[axis.key]
        if axis.kind == "uniform":
            col = (
                rng.integers(int(a), int(b) + 1, total).astype(float)
                if info.integer
                else (rng.uniform(a, b, total))
            )
        else:
            col = rng.normal(a, b, total)
            if info.integer:
                col = np.round(col)
        # A normal draw may fall outside the key's range: it is clipped to it (a mass or a
        # length just above 0).
        low = np.nextafter(info.low, np.inf) if info.low_open else info.low
        columns.append(np.clip(col, low, info.high))
    grid_part = np.repeat(points, total, axis=0)
    draws = np.tile(np.column_stack(columns), (points.shape[0], 1))
    table = np.column_stack([grid_part, draws])
    return tuple(a.key for a in grid) + tuple(a.key for a in drawn), table

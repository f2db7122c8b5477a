"""What a sweep varies: its keys, their axes (grids and distributions), and the sample table.

An axis (``KEY=a:b:n``, ``KEY=v1,v2``, ``uniform``, ``normal``, ``truncnormal``) of any of
:data:`SWEEP_KEYS` is checked when it is parsed, by the very rule the run applies; the sample
table is the grid's product times the Monte Carlo draws, the same draws at every grid point. The
keys, the validity rule and the table are in ``docs/robustness.md`` ("Axes and the sample
table").
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from twolink_mj.control.design import ZETA_PAPER, design_from_spec
from twolink_mj.errors import ConfigError
from twolink_mj.plant.perturbation import PLANT_KEYS, PlantKey, PlantPerturbation
from twolink_mj.plant.perturbation import keys_help as _keys_help
from twolink_mj.sim.disturbance import Disturbances
from twolink_mj.validate import finite, whole

# numpy, scipy, MPCSpec and TorqueLimits are imported where they are used: the keys' table
# serves `twolink sweep --help`, which imports none of them.
if TYPE_CHECKING:
    import numpy as np

INF = math.inf


@dataclasses.dataclass(frozen=True)
class SweepKey(PlantKey):
    """A key a sweep can vary: a :class:`PlantKey` (unit, valid range, meaning) and the run's check.

    Attributes:
        integer: the key takes whole numbers only (``delay``).
        rule: what the run does with a value of this key, called on it (raising ConfigError
            for a value the run refuses); the range is that rule's, written out for
            ``--help`` and for a distribution's support.
    """

    integer: bool = False
    rule: Callable[[float], object] | None = None

    @property
    def bounded(self) -> bool:
        """Whether the key has a bound on either side (a normal draw could pass it)."""
        return self.low > -INF or self.high < INF

    def check(self, value: float) -> float:
        """``value`` if it is valid for this key, else a ConfigError saying what is."""
        if not self.contains(value):
            raise ConfigError(f"{self.name} = {value:g} {self.out_of_range()}")
        if self.integer and value != int(value):
            raise ConfigError(f"{self.name} = {value:g} must be a whole number ({self.meaning})")
        if self.rule is not None:
            try:
                self.rule(value)
            except ConfigError as exc:
                raise ConfigError(f"{self.name} = {value:g} is refused by the run: {exc}") from None
        return value

    def help_line(self, widths: tuple[int, int] = (10, 14)) -> str:
        """The key's line of ``--help`` (whole-number keys say so)."""
        return super().help_line(widths) + ("; whole numbers" if self.integer else "")


def _plant_rule(name: str) -> Callable[[float], object]:
    return lambda v: PlantPerturbation.of({name: v})


def _disturbance_rule(name: str) -> Callable[[float], object]:
    return lambda v: Disturbances(**{name: int(v) if name == "delay" else v})  # type: ignore[arg-type]


def _mpc_rule(name: str) -> Callable[[float], object]:
    # The weights' own check (MPCSpec's), on a spec whose other fields are valid.
    def rule(v: float) -> object:
        from twolink_mj.control.mpc_problem import MPCSpec

        return MPCSpec(horizon=1, control_horizon=1, step=1.0, **{name: v})

    return rule


def _torque_rule(v: float) -> object:
    from twolink_mj.plant.torque_box import TorqueLimits

    return TorqueLimits((v, v))


def _finite_rule(name: str) -> Callable[[float], object]:
    return lambda v: finite(name, v)


def _keys() -> dict[str, SweepKey]:
    keys = [
        SweepKey(**dataclasses.asdict(k), rule=_plant_rule(k.name)) for k in PLANT_KEYS.values()
    ]
    keys += [
        SweepKey(
            "delay", "control periods", 0, INF, False, "measuring-to-applying delay", True,
            rule=_disturbance_rule("delay"),
        ),
        SweepKey(
            "q_noise", "rad", 0.0, INF, False, "std of the noise on the measured angles",
            rule=_disturbance_rule("q_noise"),
        ),
        SweepKey(
            "qdot_noise", "rad/s", 0.0, INF, False, "std of the noise on the measured rates",
            rule=_disturbance_rule("qdot_noise"),
        ),
        SweepKey(
            "quantization", "rad", 0.0, INF, False, "encoder resolution of the angles",
            rule=_disturbance_rule("quantization"),
        ),
        *(
            SweepKey(name, "rad", -INF, INF, False, meaning, rule=_finite_rule(name))
            for name, meaning in (
                ("q0_1", "initial angle of joint 1"),
                ("q0_2", "initial angle of joint 2"),
                ("qd_1", "target angle of joint 1"),
                ("qd_2", "target angle of joint 2"),
            )
        ),
        SweepKey(
            "w0", "rad/s", 0.0, INF, True, "natural frequency of the one-step design",
            rule=lambda v: design_from_spec(v, ZETA_PAPER),
        ),
        # eq. 21 has real roots only for ζ >= √2/2 (design_from_spec refuses less).
        SweepKey(
            "zeta", "-", ZETA_PAPER, INF, False, "damping ratio of the one-step design",
            rule=lambda v: design_from_spec(4.0, v),
        ),
        SweepKey(
            "mpc_q_e", "1/rad^2", 0.0, INF, False, "N-step MPC weight of the angle error",
            rule=_mpc_rule("q_e"),
        ),
        SweepKey(
            "mpc_q_d", "s^2/rad^2", 0.0, INF, False, "N-step MPC weight of the rate error",
            rule=_mpc_rule("q_d"),
        ),
        SweepKey(
            "mpc_r", "s^4/rad^2", 0.0, INF, False, "N-step MPC weight of v", rule=_mpc_rule("r"),
        ),
        SweepKey(
            "tau_max", "N m", 0.0, INF, True, "torque limit of both joints (instead of limits)",
            rule=_torque_rule,
        ),
    ]  # fmt: skip
    return {k.name: k for k in keys}


SWEEP_KEYS: dict[str, SweepKey] = _keys()


def keys_help() -> str:
    """One line per key with its valid range and unit, for ``--help``."""
    return _keys_help(SWEEP_KEYS, (13, 15))


@dataclasses.dataclass(frozen=True)
class Axis:
    """One varied key.

    Attributes:
        key: the key, in ``SWEEP_KEYS``.
        kind: ``"grid"`` (values given) or ``"uniform"`` / ``"normal"`` / ``"truncnormal"``
            (drawn).
        values: the grid's values, or the distribution's parameters (a, b), (mu, sigma) or
            (mu, sigma, lo, hi).
    """

    key: str
    kind: str
    values: tuple[float, ...]

    def text(self) -> str:
        """The form :func:`parse_axis` reads."""
        if self.kind == "grid":
            return f"{self.key}=" + ",".join(repr(v) for v in self.values)
        return f"{self.key}={self.kind}(" + ",".join(repr(v) for v in self.values) + ")"


_DIST = re.compile(r"^(uniform|normal|truncnormal)\(([^()]*)\)$")
_ARITY = {"uniform": 2, "normal": 2, "truncnormal": 4}


def _number(key: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ConfigError(f"axis {key}: {text!r} is not a number", param="axis") from None


def _check_distribution(
    info: SweepKey, kind: str, nums: tuple[float, ...], spec: str
) -> tuple[float, ...]:
    """A distribution's parameters if its support is valid for the key, else a ConfigError."""
    where = f"axis {info.name}={spec}"
    if kind == "uniform":
        a, b = nums
        if not a < b:
            raise ConfigError(f"{where}: needs a < b", param="axis")
        info.check(a)
        info.check(b)
        return nums
    mu, sigma = nums[0], nums[1]
    if not (math.isfinite(mu) and math.isfinite(sigma) and sigma > 0):
        raise ConfigError(f"{where}: needs a finite mean and sigma > 0", param="axis")
    if kind == "normal":
        if info.bounded:
            raise ConfigError(
                f"{where}: a normal draw can fall outside {info.name}'s valid range "
                f"{info.range_text()} [{info.unit}], which the run refuses; give "
                f"truncnormal(mu,sigma,lo,hi) with lo and hi inside it, or uniform(a,b)",
                param="axis",
            )
        return nums
    lo, hi = nums[2], nums[3]
    if not lo < hi:
        raise ConfigError(f"{where}: needs lo < hi", param="axis")
    info.check(lo)
    info.check(hi)
    return nums


def parse_axis(text: str) -> Axis:
    """``KEY=a:b:n``, ``KEY=v1,v2``, ``KEY=uniform(a,b)``, ``normal(mu,sigma)``, ``truncnormal``.

    ``KEY=truncnormal(mu,sigma,lo,hi)`` is the normal restricted to [lo, hi].

    Raises:
        ConfigError: naming the key or value and what would be valid.
    """
    usage = (
        "KEY=a:b:n (grid), KEY=v1,v2,... , KEY=uniform(a,b), KEY=normal(mu,sigma) or "
        "KEY=truncnormal(mu,sigma,lo,hi)"
    )
    key, sep, spec = (s.strip() for s in text.partition("="))
    if not sep or not key or not spec:
        raise ConfigError(f"axis {text!r} must be {usage}", param="axis")
    if key not in SWEEP_KEYS:
        raise ConfigError(
            f"axis: unknown key {key!r}; valid keys: {', '.join(SWEEP_KEYS)}", param="axis"
        )
    info = SWEEP_KEYS[key]
    match = _DIST.match(spec)
    if match:
        kind = match.group(1)
        parts = [p.strip() for p in match.group(2).split(",")]
        if len(parts) != _ARITY[kind]:
            raise ConfigError(
                f"axis {key}={spec}: {kind} takes {_ARITY[kind]} numbers; {usage}", param="axis"
            )
        nums = tuple(_number(key, p) for p in parts)
        return Axis(key, kind, _check_distribution(info, kind, nums, spec))
    if spec.count(":") == 2:
        a_text, b_text, n_text = spec.split(":")
        a, b = _number(key, a_text), _number(key, b_text)
        try:
            n = int(n_text)
        except ValueError:
            raise ConfigError(
                f"axis {key}={spec}: n = {n_text!r} must be a whole number", param="axis"
            ) from None
        if n < 1 or (n == 1 and a != b):
            raise ConfigError(
                f"axis {key}={spec}: n = {n} must be >= 2 (or 1 with a = b)", param="axis"
            )
        import numpy as np

        values = tuple(float(v) for v in np.linspace(a, b, n))
    else:
        values = tuple(_number(key, v) for v in spec.split(","))
    for v in values:
        info.check(v)
    if len(set(values)) != len(values):
        raise ConfigError(f"axis {key}={spec}: the values repeat", param="axis")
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
    import numpy as np
    from scipy.stats import truncnorm

    names = [a.key for a in axes]
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise ConfigError(f"axes: key(s) {', '.join(twice)} given more than once", param="axes")
    grid = [a for a in axes if a.kind == "grid"]
    drawn = [a for a in axes if a.kind != "grid"]
    combos = list(itertools.product(*(a.values for a in grid)))
    points = np.array(combos, dtype=float).reshape(len(combos), len(grid))
    if not drawn:
        return tuple(a.key for a in grid), points
    whole("samples", samples)
    rng = np.random.default_rng(seed)
    total = int(samples)
    columns = []
    for axis in drawn:
        info = SWEEP_KEYS[axis.key]
        if axis.kind == "uniform":
            a, b = axis.values
            col = (
                rng.integers(int(a), int(b) + 1, total).astype(float)
                if info.integer
                else (rng.uniform(a, b, total))
            )
        elif axis.kind == "normal":  # only on a key without bounds (parse_axis)
            col = rng.normal(axis.values[0], axis.values[1], total)
        else:
            mu, sigma, lo, hi = axis.values
            col = truncnorm.rvs(
                (lo - mu) / sigma, (hi - mu) / sigma, loc=mu, scale=sigma, size=total,
                random_state=rng,
            )  # fmt: skip
            # The inverse CDF can round a hair past a bound; such a draw is the bound itself.
            col = np.minimum(np.maximum(col, lo), hi)
            if info.integer:
                col = np.round(col)
        columns.append(np.asarray(col, dtype=float))
    grid_part = np.repeat(points, total, axis=0)
    draws = np.tile(np.column_stack(columns), (points.shape[0], 1))
    table = np.column_stack([grid_part, draws])
    return tuple(a.key for a in grid) + tuple(a.key for a in drawn), table

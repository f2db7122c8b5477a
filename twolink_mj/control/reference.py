"""Joint references θd(t), θ̇d(t), θ̈d(t) for tracking, with analytic derivatives.

A :class:`Reference` gives ``at(t)`` on floats (a controller's call) and ``sample(t)`` as (n, 2)
arrays. The shapes (:data:`KINDS`): :class:`StepReference`, :class:`QuinticReference`,
:class:`SineReference`, :class:`WaypointReference`, and the tip paths :class:`TipLine` and
:class:`TipCircle`, checked for reach and joint rates when made. Each is described in
``docs/tracking.md`` ("Reference shapes").
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twolink_mj.control.choices import CLASSIC_SINE
from twolink_mj.control.choices import REFERENCE_KINDS as KINDS
from twolink_mj.errors import ConfigError
from twolink_mj.plant import kinematics
from twolink_mj.plant.kinematics import ELBOWS, Elbow
from twolink_mj.validate import finite, non_negative, pair, positive

Array = NDArray[np.float64]
Sample = tuple[float, float, float, float, float, float]

# Default bounds of a tip path's joint motion: well past what the arm can do under 50 N m
# (about 15 rad/s^2), far below what a path grazing a singularity asks.
MAX_RATE = 20.0  # [rad/s]
MAX_ACCEL = 400.0  # [rad/s^2]
# Grid of the path check: at least this many points over the path's span, and <= 1 ms apart.
CHECK_POINTS = 4001
CHECK_SPACING = 1e-3  # [s]


@runtime_checkable
class Reference(Protocol):
    """What a tracking controller and the closed loop ask of a reference."""

    kind: ClassVar[str]

    def at(self, t: float) -> Sample:
        """(θd1, θd2 [rad], θ̇d1, θ̇d2 [rad/s], θ̈d1, θ̈d2 [rad/s^2]) at time t [s]."""
        ...

    def sample(self, t: ArrayLike) -> tuple[Array, Array, Array]:
        """θd [rad], θ̇d [rad/s], θ̈d [rad/s^2] at times t [s], (n,): (n, 2) each."""
        ...

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form: ``kind`` and the parameters."""
        ...


def _times(t: ArrayLike) -> Array:
    return np.atleast_1d(np.asarray(t, dtype=float))


def _at_from_sample(ref: Any, t: float) -> Sample:
    q, w, a = ref.sample(np.array([t]))
    return (
        float(q[0, 0]), float(q[0, 1]), float(w[0, 0]), float(w[0, 1]),
        float(a[0, 0]), float(a[0, 1]),
    )  # fmt: skip


def _as_dict(ref: Any) -> dict[str, Any]:
    d: dict[str, Any] = {"kind": ref.kind}
    for f in dataclasses.fields(ref):
        value = getattr(ref, f.name)
        d[f.name] = list(value) if isinstance(value, tuple) else value
    return d


@dataclasses.dataclass(frozen=True)
class StepReference:
    """A constant θd [rad], (2,): the set point of the paper's maneuvers."""

    q_target: tuple[float, float]
    kind: ClassVar[str] = "step"

    def __post_init__(self) -> None:
        object.__setattr__(self, "q_target", pair("q_target", self.q_target))

    def at(self, t: float) -> Sample:
        """θd and zero rates and accelerations."""
        return self.q_target[0], self.q_target[1], 0.0, 0.0, 0.0, 0.0

    def sample(self, t: ArrayLike) -> tuple[Array, Array, Array]:
        """θd on every row, zeros for the derivatives."""
        n = _times(t).shape[0]
        return np.tile(np.asarray(self.q_target), (n, 1)), np.zeros((n, 2)), np.zeros((n, 2))

    def as_dict(self) -> dict[str, Any]:
        """``kind`` and ``q_target``."""
        return _as_dict(self)


def quintic_profile(t: Array, move_time: float, start: float = 0.0) -> tuple[Array, Array, Array]:
    """s(τ) = 10τ³ - 15τ⁴ + 6τ⁵ with τ = (t - start)/T clipped to [0, 1], and ṡ [1/s], s̈ [1/s^2]."""
    tau = np.clip((np.asarray(t, dtype=float) - start) / move_time, 0.0, 1.0)
    s = tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2 / move_time
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / move_time**2
    return s, ds, dds


@dataclasses.dataclass(frozen=True)
class QuinticReference:
    """Minimum-jerk move from q0 to q1 [rad] in ``move_time`` [s] from ``start`` [s], held after.

    The peak acceleration is 10/√3 |q1 - q0| / T² ≈ 5.77 |Δ| / T², at τ = (3 ∓ √3)/6.
    """

    q0: tuple[float, float]
    q1: tuple[float, float]
    move_time: float
    start: float = 0.0
    kind: ClassVar[str] = "quintic"

    def __post_init__(self) -> None:
        object.__setattr__(self, "q0", pair("quintic q0", self.q0))
        object.__setattr__(self, "q1", pair("quintic q1", self.q1))
        positive("move_time", self.move_time)
        non_negative("quintic start", self.start)

    def at(self, t: float) -> Sample:
        """θd, θ̇d, θ̈d on floats."""
        tau = min(1.0, max(0.0, (t - self.start) / self.move_time))
        big_t = self.move_time
        s = tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))
        ds = 30.0 * tau * tau * (1.0 - tau) ** 2 / big_t
        dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / (big_t * big_t)
        (a1, a2), (b1, b2) = self.q0, self.q1
        d1, d2 = b1 - a1, b2 - a2
        return a1 + d1 * s, a2 + d2 * s, d1 * ds, d2 * ds, d1 * dds, d2 * dds

    def sample(self, t: ArrayLike) -> tuple[Array, Array, Array]:
        """θd, θ̇d, θ̇d at times t: (n, 2) each."""
        s, ds, dds = quintic_profile(_times(t), self.move_time, self.start)
        q0, delta = np.asarray(self.q0), np.asarray(self.q1) - np.asarray(self.q0)
        return q0 + s[:, None] * delta, ds[:, None] * delta, dds[:, None] * delta

    def as_dict(self) -> dict[str, Any]:
        """``kind`` and the parameters."""
        return _as_dict(self)


@dataclasses.dataclass(frozen=True)
class SineReference:
    """θd_i = offset_i + amplitude_i sin(2π frequency_i t + phase_i), per joint.

    Attributes:
        offset: [rad], (2,).
        amplitude: [rad], (2,).
        frequency: [Hz], (2,), > 0.
        phase: [rad], (2,).
    """

    offset: tuple[float, float]
    amplitude: tuple[float, float]
    frequency: tuple[float, float]
    phase: tuple[float, float] = (0.0, 0.0)
    kind: ClassVar[str] = "sine"

    def __post_init__(self) -> None:
        for name in ("offset", "amplitude", "frequency", "phase"):
            object.__setattr__(self, name, pair(f"sine {name}", getattr(self, name)))
        for i, f in enumerate(self.frequency):
            positive(f"sine frequency[{i}]", f)

    @classmethod
    def classic(cls) -> SineReference:
        """θd = (π/6 (1 - cos 2πt), π/4 (1 - cos 2πt)): offset = amplitude, phase -π/2."""
        return cls(**CLASSIC_SINE._asdict())

    def at(self, t: float) -> Sample:
        """θd, θ̇d, θ̈d on floats."""
        (o1, o2), (a1, a2) = self.offset, self.amplitude
        (f1, f2), (p1, p2) = self.frequency, self.phase
        w1, w2 = 2.0 * math.pi * f1, 2.0 * math.pi * f2
        s1, c1 = math.sin(w1 * t + p1), math.cos(w1 * t + p1)
        s2, c2 = math.sin(w2 * t + p2), math.cos(w2 * t + p2)
        return (
            o1 + a1 * s1, o2 + a2 * s2, a1 * w1 * c1, a2 * w2 * c2,
            -a1 * w1 * w1 * s1, -a2 * w2 * w2 * s2,
        )  # fmt: skip

    def sample(self, t: ArrayLike) -> tuple[Array, Array, Array]:
        """θd, θ̇d, θ̈d at times t: (n, 2) each."""
        tt = _times(t)[:, None]
        w = 2.0 * math.pi * np.asarray(self.frequency)
        arg = w * tt + np.asarray(self.phase)
        a = np.asarray(self.amplitude)
        return (
            np.asarray(self.offset) + a * np.sin(arg),
            a * w * np.cos(arg),
            -a * w * w * np.sin(arg),
        )

    def as_dict(self) -> dict[str, Any]:
        """``kind`` and the parameters."""
        return _as_dict(self)


@dataclasses.dataclass(frozen=True)
class WaypointReference:
    """Timed joint waypoints joined by a C² cubic spline, at rest at the first and last.

    Attributes:
        times: waypoint times [s], (m,), strictly increasing, m >= 2.
        angles: waypoint angles [rad], (m, 2) as a tuple of pairs.
        source: the CSV file they came from, or None.
    """

    times: tuple[float, ...]
    angles: tuple[tuple[float, float], ...]
    source: str | None = None
    kind: ClassVar[str] = "waypoints"
    _spline: Any = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        where = f" in {self.source!r}" if self.source else ""
        times = tuple(finite(f"waypoint time {i}{where}", x) for i, x in enumerate(self.times))
        angles = tuple(pair(f"waypoint {i}{where}", a) for i, a in enumerate(self.angles))
        if len(times) < 2 or len(times) != len(angles):
            raise ConfigError(
                f"waypoints{where}: need at least 2 rows of (t, q1, q2); got {len(times)} "
                f"times and {len(angles)} angle pairs"
            )
        for i in range(1, len(times)):
            if not times[i] > times[i - 1]:
                raise ConfigError(
                    f"waypoints{where}: times must increase strictly; row {i} has t = "
                    f"{times[i]:g} s after t = {times[i - 1]:g} s"
                )
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "angles", angles)
        from scipy.interpolate import CubicSpline  # 0.2-0.8 s to import; only waypoints need it

        spline = CubicSpline(np.asarray(times), np.asarray(angles), bc_type="clamped")
        object.__setattr__(self, "_spline", spline)

    @classmethod
    def from_csv(cls, path: str | Path) -> WaypointReference:
        """Rows ``t, q1, q2`` [s, rad, rad], an optional header line, ``#`` comments.

        Raises:
            ConfigError: naming the file, the row and the problem.
        """
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"waypoints file {str(path)!r} cannot be read: {exc}") from None
        times: list[float] = []
        angles: list[tuple[float, float]] = []
        rows = [r for r in csv.reader(text.splitlines()) if r and not r[0].lstrip().startswith("#")]
        for k, row in enumerate(rows, start=1):
            try:
                values = [float(x) for x in row]
            except ValueError:
                if k == 1:
                    continue  # a header
                raise ConfigError(
                    f"waypoints file {str(path)!r}, row {k}: {row!r} is not three numbers "
                    "t [s], q1 [rad], q2 [rad]"
                ) from None
            if len(values) != 3:
                raise ConfigError(
                    f"waypoints file {str(path)!r}, row {k}: {len(values)} values; give "
                    "t [s], q1 [rad], q2 [rad]"
                )
            times.append(values[0])
            angles.append((values[1], values[2]))
        return cls(tuple(times), tuple(angles), source=str(path))

    def at(self, t: float) -> Sample:
        """θd, θ̇d, θ̈d on floats."""
        return _at_from_sample(self, t)

    def sample(self, t: ArrayLike) -> tuple[Array, Array, Array]:
        """θd, θ̇d, θ̈d at times t: (n, 2) each; held (zero rates) outside the waypoints."""
        tt = np.clip(_times(t), self.times[0], self.times[-1])
        inside = ((_times(t) >= self.times[0]) & (_times(t) <= self.times[-1]))[:, None]
        s = self._spline
        return s(tt), np.where(inside, s(tt, 1), 0.0), np.where(inside, s(tt, 2), 0.0)

    def as_dict(self) -> dict[str, Any]:
        """``kind``, the times, the angles and the source file."""
        return {
            "kind": self.kind,
            "times": list(self.times),
            "angles": [list(a) for a in self.angles],
            "source": self.source,
        }


class TipPath:
    """A tip path p(t) [m] in the paper's plane, followed by closed-form inverse kinematics.

    Subclasses give ``path(t) -> (p, ṗ, p̈)`` [m, m/s, m/s^2], (n, 2) each, the time span
    that covers the whole path (``span``), a centre direction for the shoulder angle's branch
    cut, and ``_slowed(factor)`` (the same path ``factor`` times slower).
    """

    kind: ClassVar[str]
    lengths: tuple[float, float]
    elbow: Elbow
    max_rate: float
    max_accel: float
    _cut: float

    def path(self, t: Array) -> tuple[Array, Array, Array]:
        """Tip position, velocity, acceleration at times t [s]: (n, 2) each."""
        raise NotImplementedError

    def span(self) -> tuple[float, float]:
        """The times [s] over which the path covers every point it will ever visit."""
        raise NotImplementedError

    def _centre(self) -> tuple[float, float]:
        raise NotImplementedError

    def _timing(self) -> str:
        raise NotImplementedError

    def sample(self, t: ArrayLike) -> tuple[Array, Array, Array]:
        """θd, θ̇d, θ̈d at times t: (n, 2) each."""
        p, dp, ddp = self.path(_times(t))
        q = kinematics.inverse(self.lengths, p, self.elbow)
        # atan2 jumps by 2π behind the shoulder; put the jump opposite the path's centre.
        q[:, 0] = self._cut + np.mod(q[:, 0] - self._cut + math.pi, 2 * math.pi) - math.pi
        w, a = kinematics.joint_motion(self.lengths, q, dp, ddp)
        return q, w, a

    def at(self, t: float) -> Sample:
        """θd, θ̇d, θ̈d on floats."""
        return _at_from_sample(self, t)

    def check(self) -> None:
        """Refuse a path out of reach or too fast for the joints near a singularity.

        Raises:
            ConfigError: naming the first unreachable time and point; or, for a path whose
                joint rates or accelerations pass ``max_rate``/``max_accel``, where and how
                much slower it must go.
        """
        t0, t1 = self.span()
        n = max(CHECK_POINTS, math.ceil((t1 - t0) / CHECK_SPACING) + 1)
        t = np.linspace(t0, t1, n)
        p, _, _ = self.path(t)
        l1, l2 = self.lengths
        r = np.hypot(p[:, 0], p[:, 1])
        out = (r > l1 + l2) | (r < abs(l1 - l2))
        if np.any(out):
            i = int(np.argmax(out))
            why = (
                f"> l1 + l2 = {l1 + l2:g} m"
                if r[i] > l1 + l2
                else f"< |l1 - l2| = {abs(l1 - l2):g} m (too close to the base)"
            )
            raise ConfigError(
                f"{self.kind} path leaves the workspace: first at t = {t[i]:.4g} s, tip "
                f"({p[i, 0]:.6g}, {p[i, 1]:.6g}) m, |p| = {r[i]:.6g} m {why}; the arm reaches "
                f"{abs(l1 - l2):g} <= |p| <= {l1 + l2:g} m"
            )
        q, w, a = self.sample(t)
        s2 = np.abs(np.sin(q[:, 1]))
        rate = np.max(np.abs(w), axis=1)
        accel = np.max(np.abs(a), axis=1)
        with np.errstate(invalid="ignore"):
            over = ~((rate <= self.max_rate) & (accel <= self.max_accel))
        if np.any(over):
            i = int(np.argmax(over))
            worst_rate = float(np.nanmax(np.where(np.isfinite(rate), rate, np.inf)))
            worst_accel = float(np.nanmax(np.where(np.isfinite(accel), accel, np.inf)))
            factor = max(worst_rate / self.max_rate, math.sqrt(worst_accel / self.max_accel), 1.0)
            hint = (
                f"slow it down: {self._timing()} >= {factor * self._duration():.4g} s keeps "
                "the joints within both, or keep the path off the singular circles |p| = "
                f"{l1 + l2:g} m and |p| = {abs(l1 - l2):g} m"
                if math.isfinite(factor)
                else f"it passes through a singular point (sin θ2 = 0); keep it off |p| = "
                f"{l1 + l2:g} m and |p| = {abs(l1 - l2):g} m"
            )
            raise ConfigError(
                f"{self.kind} path is too fast for the joints near a singularity: at t = "
                f"{t[i]:.4g} s, tip ({p[i, 0]:.6g}, {p[i, 1]:.6g}) m, |sin θ2| = {s2[i]:.3g}, "
                f"the joints need |θ̇| up to {worst_rate:.4g} rad/s (max_rate {self.max_rate:g}) "
                f"and |θ̈| up to {worst_accel:.4g} rad/s^2 (max_accel {self.max_accel:g}); " + hint,
                param=self._timing(),
            )

    def _duration(self) -> float:
        raise NotImplementedError

    def tip_at(self, t: ArrayLike) -> Array:
        """The path's tip positions [m] at times t [s], (n, 2)."""
        return self.path(_times(t))[0]


@dataclasses.dataclass(frozen=True)
class TipLine(TipPath):
    """The tip from ``start`` to ``end`` [m] on a straight line, minimum-jerk timing.

    Attributes:
        start: first point (x, y) [m].
        end: last point (x, y) [m].
        move_time: duration of the move [s]; held at ``end`` after it.
        lengths: link lengths (l1, l2) [m] of the controller's model.
        elbow: the inverse kinematics' branch (sign of θ2).
        max_rate: largest joint rate the path may ask [rad/s].
        max_accel: largest joint acceleration the path may ask [rad/s^2].
    """

    start: tuple[float, float]
    end: tuple[float, float]
    move_time: float
    lengths: tuple[float, float] = (1.0, 1.0)
    elbow: Elbow = "positive"
    max_rate: float = MAX_RATE
    max_accel: float = MAX_ACCEL
    kind: ClassVar[str] = "line"

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", pair("line start", self.start))
        object.__setattr__(self, "end", pair("line end", self.end))
        positive("move_time", self.move_time)
        _frozen_check(self)

    def _centre(self) -> tuple[float, float]:
        return (0.5 * (self.start[0] + self.end[0]), 0.5 * (self.start[1] + self.end[1]))

    def span(self) -> tuple[float, float]:
        """[0, move_time]."""
        return 0.0, self.move_time

    def _timing(self) -> str:
        return "move_time"

    def _duration(self) -> float:
        return self.move_time

    def path(self, t: Array) -> tuple[Array, Array, Array]:
        """The line: p = start + (end - start) s(t / move_time)."""
        s, ds, dds = quintic_profile(t, self.move_time)
        p0, d = np.asarray(self.start), np.asarray(self.end) - np.asarray(self.start)
        return p0 + s[:, None] * d, ds[:, None] * d, dds[:, None] * d

    def as_dict(self) -> dict[str, Any]:
        """``kind`` and the parameters."""
        return _as_dict(self)


@dataclasses.dataclass(frozen=True)
class TipCircle(TipPath):
    """The tip around a circle at constant speed, p = c + R (cos φ, sin φ), φ = φ0 ± 2π t / T.

    Attributes:
        center: c (x, y) [m].
        radius: R [m], > 0.
        period: T, one turn [s], > 0.
        phase: φ0 at t = 0 [rad].
        clockwise: turn clockwise in the (x, y) plane (φ decreasing) instead of counter-.
        lengths: link lengths (l1, l2) [m] of the controller's model.
        elbow: the inverse kinematics' branch (sign of θ2).
        max_rate: largest joint rate the path may ask [rad/s].
        max_accel: largest joint acceleration the path may ask [rad/s^2].
    """

    center: tuple[float, float]
    radius: float
    period: float
    phase: float = 0.0
    clockwise: bool = False
    lengths: tuple[float, float] = (1.0, 1.0)
    elbow: Elbow = "positive"
    max_rate: float = MAX_RATE
    max_accel: float = MAX_ACCEL
    kind: ClassVar[str] = "circle"

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", pair("circle center", self.center))
        positive("radius", self.radius)
        positive("period", self.period)
        finite("circle phase", self.phase)
        if math.hypot(*self.center) <= self.radius:
            raise ConfigError(
                f"circle of radius {self.radius:g} m about ({self.center[0]:g}, "
                f"{self.center[1]:g}) m encloses the shoulder (|center| = "
                f"{math.hypot(*self.center):.4g} m <= radius): the shoulder would have to turn "
                "without end; give a circle that leaves the base outside"
            )
        _frozen_check(self)

    def _centre(self) -> tuple[float, float]:
        return self.center

    def span(self) -> tuple[float, float]:
        """One period, [0, T]: the path repeats."""
        return 0.0, self.period

    def _timing(self) -> str:
        return "period"

    def _duration(self) -> float:
        return self.period

    def path(self, t: Array) -> tuple[Array, Array, Array]:
        """p, ṗ, p̈ of the circle."""
        w = (-1.0 if self.clockwise else 1.0) * 2.0 * math.pi / self.period
        phi = self.phase + w * t
        c, s = np.cos(phi), np.sin(phi)
        r = self.radius
        p = np.stack([self.center[0] + r * c, self.center[1] + r * s], -1)
        dp = np.stack([-r * w * s, r * w * c], -1)
        ddp = np.stack([-r * w * w * c, -r * w * w * s], -1)
        return p, dp, ddp

    def as_dict(self) -> dict[str, Any]:
        """``kind`` and the parameters."""
        return _as_dict(self)


def _frozen_check(path: TipPath) -> None:
    """Validate a frozen tip path: set the checked fields, then :meth:`TipPath.check`."""
    object.__setattr__(path, "lengths", pair("link lengths", path.lengths))
    positive("link length l1", path.lengths[0])
    positive("link length l2", path.lengths[1])
    if path.elbow not in ELBOWS:
        raise ConfigError(f"elbow = {path.elbow!r}; valid: {ELBOWS}")
    positive("max_rate", path.max_rate)
    positive("max_accel", path.max_accel)
    cx, cy = path._centre()
    object.__setattr__(path, "_cut", math.atan2(cx, cy))
    path.check()


def start_state(ref: Reference, t0: float = 0.0) -> tuple[tuple[float, float], tuple[float, float]]:
    """(θd(t0), θ̇d(t0)): the state that starts a run on the reference."""
    q1, q2, w1, w2, _, _ = ref.at(t0)
    return (q1, q2), (w1, w2)


def reference_from_dict(d: dict[str, Any]) -> Reference:
    """The inverse of ``as_dict`` (a manifest's ``reference``).

    Raises:
        ConfigError: an unknown kind or bad parameters.
    """
    d = dict(d)
    kind = d.pop("kind", None)
    classes: dict[str, Any] = {
        "step": StepReference,
        "quintic": QuinticReference,
        "sine": SineReference,
        "waypoints": WaypointReference,
        "line": TipLine,
        "circle": TipCircle,
    }
    if kind not in classes:
        raise ConfigError(f"reference kind = {kind!r}; valid: {KINDS}")
    if kind == "waypoints":
        d["times"] = tuple(d["times"])
        d["angles"] = tuple(tuple(a) for a in d["angles"])
    try:
        ref: Reference = classes[kind](**d)
    except TypeError as exc:
        raise ConfigError(f"reference {kind!r}: {exc}") from None
    return ref

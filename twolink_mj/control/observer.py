"""A disturbance observer on the feedback-linearized arm: (θ, θ̇, d) from the measured angles.

Each joint on its own is θ̈ = v + d, with a lumped disturbance d taken as constant. A current
(filtered) estimator of x = (θ, θ̇, d), v held over the measured interval T between calls, with
its gain placed by poles or by a steady-state Kalman design (:class:`ObserverDesign`) and cached
per T; at a steady state d̂ = -v. The derivation is in ``docs/controllers.md`` ("The disturbance
observer"); its use for offset-free control, in ``docs/robustness.md``.
"""

from __future__ import annotations

import cmath
import dataclasses
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solve_discrete_are

from twolink_mj.errors import ConfigError
from twolink_mj.validate import non_negative, pair, positive

Array = NDArray[np.float64]
DesignKind = Literal["poles", "kalman"]

# Default observer poles [rad/s]: five times the paper's w0 = 4 rad/s, a triple real pole.
DEFAULT_POLES: tuple[complex, complex, complex] = (-20.0, -20.0, -20.0)
# Intervals are rounded to this resolution [s] before a gain is designed (and cached).
_PERIOD_RESOLUTION = 1e-9


def transition(period: float) -> tuple[Array, Array]:
    """A (3, 3) and B (3,) of one joint's (θ, θ̇, d) over ``period`` T [s] with v held."""
    t = period
    a = np.array([[1.0, t, 0.5 * t * t], [0.0, 1.0, t], [0.0, 0.0, 1.0]])
    b = np.array([0.5 * t * t, t, 0.0])
    return a, b


def _check_poles(poles: Sequence[complex]) -> tuple[complex, complex, complex]:
    try:
        p = tuple(complex(s) for s in poles)
    except (TypeError, ValueError):
        raise ConfigError(f"observer poles = {poles!r}: give three numbers [rad/s]") from None
    if len(p) != 3:
        raise ConfigError(f"observer poles = {poles!r}: give exactly three, one per state")
    for s in p:
        if not (cmath.isfinite(s) and s.real < 0.0):
            raise ConfigError(
                f"observer pole {s!r} [rad/s] must be finite with a negative real part"
            )
    unmatched = [s for s in p if s.imag != 0.0 and not any(abs(s.conjugate() - r) == 0 for r in p)]
    if unmatched:
        raise ConfigError(f"observer poles = {poles!r}: complex poles must come in conjugate pairs")
    return p[0], p[1], p[2]


@dataclasses.dataclass(frozen=True)
class ObserverDesign:
    """How the observer's gain is chosen (equations: module docstring).

    Build it with :meth:`from_poles` or :meth:`kalman`.

    Attributes:
        kind: ``"poles"`` or ``"kalman"``.
        poles: continuous-time poles s_i of the estimation error [rad/s], (3,) (``"poles"``).
        accel_std: σ_a, std of the unmodeled acceleration held over an interval [rad/s^2]
            (``"kalman"``).
        disturbance_rate_std: σ_δ, random-walk intensity of d [rad/s^2/√s], > 0 (``"kalman"``).
        measurement_std: σ_y, std of the angle measurement [rad], > 0 (``"kalman"``).
    """

    kind: DesignKind = "poles"
    poles: tuple[complex, complex, complex] = DEFAULT_POLES
    accel_std: float = 0.0
    disturbance_rate_std: float = 1.0
    measurement_std: float = 1e-3

    def __post_init__(self) -> None:
        if self.kind not in ("poles", "kalman"):
            raise ConfigError(f"observer kind = {self.kind!r}; valid: 'poles', 'kalman'")
        object.__setattr__(self, "poles", _check_poles(self.poles))
        non_negative("observer accel_std", self.accel_std)
        positive("observer disturbance_rate_std", self.disturbance_rate_std)
        positive("observer measurement_std", self.measurement_std)

    @classmethod
    def from_poles(cls, poles: Sequence[complex] = DEFAULT_POLES) -> ObserverDesign:
        """Place the error's poles at ``poles`` [rad/s] (three, Re < 0, conjugate pairs)."""
        return cls(kind="poles", poles=_check_poles(poles))

    @classmethod
    def kalman(
        cls, *, accel_std: float, disturbance_rate_std: float, measurement_std: float
    ) -> ObserverDesign:
        """The steady-state Kalman filter for these noise levels (see the attributes)."""
        return cls(
            kind="kalman",
            accel_std=accel_std,
            disturbance_rate_std=disturbance_rate_std,
            measurement_std=measurement_std,
        )

    def gain(self, period: float) -> Array:
        """L (3,) of the current estimator for the interval ``period`` T [s], > 0."""
        t = positive("observer period", period)
        a, b = transition(t)
        c = np.array([1.0, 0.0, 0.0])
        if self.kind == "poles":
            z = [cmath.exp(s * t) for s in self.poles]
            coeffs = np.real(np.poly(z))  # φ(z) = z³ + c1 z² + c2 z + c3
            phi = a @ a @ a + coeffs[1] * (a @ a) + coeffs[2] * a + coeffs[3] * np.eye(3)
            ca = c @ a
            obs = np.stack([ca, ca @ a, ca @ a @ a])
            return np.asarray(phi @ np.linalg.solve(obs, np.array([0.0, 0.0, 1.0])), dtype=float)
        q = self.accel_std**2 * np.outer(b, b)
        q[2, 2] += self.disturbance_rate_std**2 * t
        r = self.measurement_std**2
        p = solve_discrete_are(a.T, c[:, None], q, np.array([[r]]))
        return np.asarray(p @ c / (c @ p @ c + r), dtype=float)

    def error_matrix(self, period: float) -> Array:
        """F = (I - L C) A (3, 3): the estimation error's one-interval map."""
        a, _ = transition(positive("observer period", period))
        gain = self.gain(period)
        return np.asarray((np.eye(3) - np.outer(gain, (1.0, 0.0, 0.0))) @ a, dtype=float)

    def as_dict(self) -> dict[str, object]:
        """JSON-ready form."""
        if self.kind == "poles":
            return {
                "kind": "poles",
                "poles_rad_s": [[s.real, s.imag] if s.imag else s.real for s in self.poles],
            }
        return {
            "kind": "kalman",
            "accel_std_rad_s2": self.accel_std,
            "disturbance_rate_std": self.disturbance_rate_std,
            "measurement_std_rad": self.measurement_std,
        }


@dataclasses.dataclass(frozen=True)
class Estimate:
    """The observer's estimate at one control call.

    Attributes:
        q: angles θ̂ [rad], (2,).
        qdot: rates θ̇̂ [rad/s], (2,).
        d: lumped disturbances d̂ [rad/s^2], (2,).
    """

    q: tuple[float, float]
    qdot: tuple[float, float]
    d: tuple[float, float]


class DisturbanceObserver:
    """The current estimator of (θ, θ̇, d) for both joints, one decoupled copy per joint.

    Call :meth:`reset` before a run, then at each control call :meth:`update` with the measured
    angles (it returns the estimate) and, once the torque is decided, :meth:`hold` with the v
    the arm really gets until the next call.

    Attributes:
        design: how the gain is chosen.
    """

    def __init__(self, design: ObserverDesign | None = None) -> None:
        if design is not None and not isinstance(design, ObserverDesign):
            raise ConfigError(f"observer design = {design!r} must be an ObserverDesign or None")
        self.design = design if design is not None else ObserverDesign()
        self._gains: dict[float, tuple[float, float, float]] = {}
        self.reset((0.0, 0.0), (0.0, 0.0))

    def reset(
        self,
        q: tuple[float, float],
        qdot: tuple[float, float],
        d: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        """Start again from angles q [rad], rates qdot [rad/s] and disturbances d [rad/s^2].

        The first :meth:`update` takes its measured angles as θ̂ in place of ``q``.
        """
        self._x = [*pair("observer q", q), *pair("observer qdot", qdot), *pair("observer d", d)]
        self._t: float | None = None
        self._v = (0.0, 0.0)

    def gain(self, period: float) -> tuple[float, float, float]:
        """L of the interval ``period`` [s], rounded to 1 ns and cached."""
        key = round(period / _PERIOD_RESOLUTION) * _PERIOD_RESOLUTION
        gain = self._gains.get(key)
        if gain is None:
            if key <= 0.0:
                raise ConfigError(
                    f"observer interval = {period!r} s: control calls must advance in time"
                )
            g = self.design.gain(key)
            gain = (float(g[0]), float(g[1]), float(g[2]))
            self._gains[key] = gain
        return gain

    def update(self, t: float, y1: float, y2: float) -> Estimate:
        """Predict from the last call over t - t_prev with the held v, correct with y [rad].

        Args:
            t: time of this call [s].
            y1: measured angle of joint 1 [rad].
            y2: measured angle of joint 2 [rad].
        """
        x = self._x
        if self._t is None:
            x[0], x[1] = y1, y2
        else:
            period = t - self._t
            l0, l1, l2 = self.gain(period)
            half = 0.5 * period * period
            for j, y in ((0, y1), (1, y2)):
                a = self._v[j] + x[4 + j]
                th = x[j] + period * x[2 + j] + half * a
                w = x[2 + j] + period * a
                r = y - th
                x[j] = th + l0 * r
                x[2 + j] = w + l1 * r
                x[4 + j] += l2 * r
        self._t = float(t)
        return Estimate((x[0], x[1]), (x[2], x[3]), (x[4], x[5]))

    def hold(self, v1: float, v2: float) -> None:
        """The v [rad/s^2] the arm gets from now to the next :meth:`update`."""
        self._v = (float(v1), float(v2))

    @property
    def estimate(self) -> Estimate:
        """The latest estimate."""
        x = self._x
        return Estimate((x[0], x[1]), (x[2], x[3]), (x[4], x[5]))


def check_feedback(feedback: str) -> Literal["measured", "observer"]:
    """``feedback`` if it names a valid state source, else a ConfigError."""
    if feedback not in FEEDBACKS:
        raise ConfigError(
            f"feedback = {feedback!r}; valid: 'measured' (the measured θ, θ̇) or "
            "'observer' (the observer's θ̂, θ̇̂: angles only)"
        )
    return feedback  # type: ignore[return-value]


FEEDBACKS: tuple[str, ...] = ("measured", "observer")
Feedback = Literal["measured", "observer"]

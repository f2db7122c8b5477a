"""What happens between the plant and the controller: noise, quantization, delay, a push.

A :class:`Disturbances` holds everything of a run that is neither the plant (the MJCF,
:mod:`twolink_mj.plant.perturbation`) nor the controller; :class:`TorqueDisturbance` is an
external joint torque, and :data:`DIVERGENCE_RATE` the rate past which a run is diverged. The
exact semantics, which the scalar loop and the batch engine share to the bit, are in
``docs/simulation.md`` ("Disturbances").
"""

from __future__ import annotations

import dataclasses
import math

from twolink_mj.errors import ConfigError
from twolink_mj.validate import non_negative, pair, whole

DIVERGENCE_RATE = 1e4
"""The largest true joint rate |q̇i| [rad/s] of a run that has not diverged.

10^4 rad/s is about 1600 turns a second: three orders of magnitude above anything the arm
reaches under its own controller (a few rad/s on the paper's maneuver, tens on a hard swing),
and far below MuJoCo's own warning (``mjMAXVAL`` = 1e10 on qacc), so an unstable loop (too
much delay, a gain error) is stopped while the state is still finite and meaningful.
"""


@dataclasses.dataclass(frozen=True)
class TorqueDisturbance:
    """An external joint torque, a step or a pulse.

    Attributes:
        tau: torque on joint 1 and joint 2 [N m].
        start: when it begins [s], >= 0.
        duration: how long it lasts [s], > 0; ``math.inf`` for a step.
    """

    tau: tuple[float, float]
    start: float = 0.0
    duration: float = math.inf

    def __post_init__(self) -> None:
        object.__setattr__(self, "tau", pair("disturbance torque", self.tau))
        non_negative("disturbance start", self.start)
        if not (self.duration > 0):
            raise ConfigError(f"disturbance duration = {self.duration!r} must be > 0 [s]")

    @classmethod
    def parse(cls, text: str) -> TorqueDisturbance:
        """``step:TAU1,TAU2@START`` or ``pulse:TAU1,TAU2@START+DURATION`` [N m, s].

        Examples: ``step:5,0@1`` (5 N m on the shoulder from t = 1 s), ``pulse:0,-20@0.5+0.1``.
        """
        usage = (
            f"disturbance {text!r} must be step:TAU1,TAU2@START or "
            "pulse:TAU1,TAU2@START+DURATION [N m, s], e.g. step:5,0@1 or pulse:0,-20@0.5+0.1"
        )
        kind, sep, rest = text.partition(":")
        torque, at, when = rest.partition("@")
        if not sep or not at or kind not in ("step", "pulse"):
            raise ConfigError(usage)
        try:
            tau = tuple(float(x) for x in torque.split(","))
            if kind == "step":
                start, duration = float(when), math.inf
            else:
                s, plus, d = when.partition("+")
                if not plus:
                    raise ValueError
                start, duration = float(s), float(d)
        except ValueError:
            raise ConfigError(usage) from None
        if len(tau) != 2:
            raise ConfigError(usage)
        return cls((tau[0], tau[1]), start, duration)

    def text(self) -> str:
        """The form :meth:`parse` reads."""
        tau = f"{self.tau[0]:g},{self.tau[1]:g}@{self.start:g}"
        return f"step:{tau}" if math.isinf(self.duration) else f"pulse:{tau}+{self.duration:g}"

    def active(self, t: float) -> bool:
        """True on a physics step that starts at ``t`` [s]."""
        return self.start <= t < self.start + self.duration


@dataclasses.dataclass(frozen=True)
class Disturbances:
    """Noise, quantization, delay and an external torque (semantics: module docstring).

    Attributes:
        q_noise: std of the noise on the measured angles [rad].
        qdot_noise: std of the noise on the measured rates [rad/s].
        quantization: encoder resolution of the measured angles [rad]; 0 = none.
        delay: whole control periods between measuring and applying, >= 0.
        torque: an external joint torque, or None.
    """

    q_noise: float = 0.0
    qdot_noise: float = 0.0
    quantization: float = 0.0
    delay: int = 0
    torque: TorqueDisturbance | None = None

    def __post_init__(self) -> None:
        non_negative("q_noise", self.q_noise)
        non_negative("qdot_noise", self.qdot_noise)
        non_negative("quantization", self.quantization)
        object.__setattr__(self, "delay", whole("delay", self.delay, 0, of="periods"))

    def __bool__(self) -> bool:
        return bool(
            self.q_noise or self.qdot_noise or self.quantization or self.delay or self.torque
        )

    def as_dict(self) -> dict[str, object]:
        """JSON-ready form."""
        return {
            "q_noise_rad": self.q_noise,
            "qdot_noise_rad_s": self.qdot_noise,
            "quantization_rad": self.quantization,
            "delay_periods": self.delay,
            "torque": None if self.torque is None else self.torque.text(),
        }


def quantize(x: float, step: float) -> float:
    """``step · round(x / step)``; x itself for step = 0."""
    return step * round(x / step) if step > 0 else x

"""The references' named options, as plain text and numbers: their kinds, the classic sine.

Apart from :mod:`.reference`, which imports numpy, so that the command line's ``--help`` lists
and prints them without it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

REFERENCE_KINDS: tuple[str, ...] = ("step", "quintic", "sine", "waypoints", "line", "circle")


class SineParameters(NamedTuple):
    """A sine reference's parameters per joint: θd = offset + amplitude sin(2π f t + phase).

    Attributes:
        offset: [rad], (2,).
        amplitude: [rad], (2,).
        frequency: f [Hz], (2,).
        phase: [rad], (2,).
    """

    offset: tuple[float, float]
    amplitude: tuple[float, float]
    frequency: tuple[float, float]
    phase: tuple[float, float]


# θd = (π/6 (1 - cos 2πt), π/4 (1 - cos 2πt)): offset = amplitude, phase -π/2.
CLASSIC_SINE = SineParameters(
    offset=(math.pi / 6, math.pi / 4),
    amplitude=(math.pi / 6, math.pi / 4),
    frequency=(1.0, 1.0),
    phase=(-math.pi / 2, -math.pi / 2),
)

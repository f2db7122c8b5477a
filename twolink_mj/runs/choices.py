"""The paper's maneuver and design, the defaults of a run, as plain numbers.

Apart from :mod:`.config`, which imports numpy and MuJoCo, so that the command line's
``--help`` prints them without either.
"""

from __future__ import annotations

import math

PAPER_Q0 = (math.pi / 2, -math.pi / 2)  # θ0 [rad]
PAPER_QD = (-math.pi / 2, math.pi / 2)  # θd [rad]
PAPER_W0 = 4.0  # closed-loop natural frequency [rad/s]
PAPER_DURATION = 3.0  # simulated time [s]

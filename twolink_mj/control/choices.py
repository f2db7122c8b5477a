"""The control layer's named options, as plain text and numbers, for the command line's help.

The references' kinds and the classic sine, the QP and NLP solvers, the NMPC's default timing:
apart from :mod:`.reference`, :mod:`.mpc_qp` and :mod:`.nmpc`, which import numpy, OSQP and
CasADi, so that ``--help`` lists and prints them without any of those.
"""

from __future__ import annotations

import math
from typing import Literal, NamedTuple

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

QPSolverName = Literal["daqp", "osqp"]
QP_SOLVERS: tuple[str, ...] = ("daqp", "osqp")
NMPCSolver = Literal["fatrop", "ipopt", "sqp"]
NMPC_SOLVERS: tuple[str, ...] = ("fatrop", "ipopt", "sqp")


class NMPCDefaults(NamedTuple):
    """The nonlinear MPC's default timing and solver (:class:`~.nmpc.NMPCSpec`'s defaults).

    Attributes:
        horizon: shooting intervals N.
        step: interval length δ [s].
        period: control period [s].
        solver: the NLP solver, one of ``NMPC_SOLVERS``.
    """

    horizon: int
    step: float
    period: float
    solver: NMPCSolver


NMPC_DEFAULTS = NMPCDefaults(horizon=20, step=0.05, period=0.02, solver="fatrop")

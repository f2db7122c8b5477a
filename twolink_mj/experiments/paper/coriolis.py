"""The paper's printed Coriolis vector against the derived one, in the closed loop.

The printed C = [-h (2 θ̇1 θ̇2 + θ̇1²), -h θ̇1 θ̇2] and the Euler-Lagrange one
C = [-h (2 θ̇1 θ̇2 + θ̇2²), h θ̇1²] (h = M2 L1 L2 sin θ2) agree exactly when θ̇2 = -θ̇1, which
holds at all times on the paper's maneuver (θ1 = -θ2 throughout). A controller built on the
printed C then linearizes the arm exactly there, and only a maneuver without that symmetry
shows its error.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from twolink_mj.experiments.paper.runs import Runner, paper_config
from twolink_mj.runs.config import PAPER_Q0, PAPER_QD, PAPER_W0, RunConfig, execute

# A maneuver with no θ̇2 = -θ̇1 symmetry: different steps on the two joints.
ASYMMETRIC_Q0 = (0.3, 0.2)
ASYMMETRIC_QD = (1.2, -0.8)


@dataclasses.dataclass(frozen=True)
class CoriolisAblation:
    """The same maneuver under a controller built on each C vector.

    Attributes:
        q0: initial angles [rad], (2,).
        qd: desired angles [rad], (2,).
        symmetry: max |θ̇1 + θ̇2| over the run with the derived C [rad/s].
        departure: max |θ_printed - θ_derived| per joint [rad], (2,).
        tracking_printed: max |θ - θ_ideal| per joint with the printed C [rad], (2,), where
            θ_ideal is the exact response of the linearized loop.
        tracking_derived: the same with the derived C [rad], (2,).
        torque_departure: max |τ_printed - τ_derived| per joint [N m], (2,).
    """

    q0: tuple[float, float]
    qd: tuple[float, float]
    symmetry: float
    departure: tuple[float, float]
    tracking_printed: tuple[float, float]
    tracking_derived: tuple[float, float]
    torque_departure: tuple[float, float]


def _pair(a: np.ndarray) -> tuple[float, float]:
    return float(a[0]), float(a[1])


def ablation_configs(
    q0: tuple[float, float], qd: tuple[float, float], w0: float, gravity: float
) -> dict[str, RunConfig]:
    """The two runs of :func:`coriolis_ablation`, by the controller's C."""
    return {
        c: paper_config(w0, gravity, q0=q0, q_target=qd, duration=3.0, coriolis=c)
        for c in ("lagrangian", "printed")
    }


def coriolis_ablation(
    q0: tuple[float, float],
    qd: tuple[float, float],
    *,
    w0: float = PAPER_W0,
    gravity: float = 10.0,
    run: Runner = execute,
) -> CoriolisAblation:
    """Run ``q0 -> qd`` with the derived and the printed C; measure how far they part.

    Both runs use the reproduction's continuous linearization, so that any departure comes
    from C alone (a τ held over 1 ms would itself break the symmetry by about 1e-2 rad/s).
    """
    results = {c: run(config) for c, config in ablation_configs(q0, qd, w0, gravity).items()}
    derived, printed = results["lagrangian"].trajectory, results["printed"].trajectory
    derived_linear, printed_linear = results["lagrangian"].q_linear, results["printed"].q_linear
    return CoriolisAblation(
        q0=q0,
        qd=qd,
        symmetry=float(np.max(np.abs(derived.qdot[:, 0] + derived.qdot[:, 1]))),
        departure=_pair(np.max(np.abs(printed.q - derived.q), axis=0)),
        tracking_printed=_pair(np.max(np.abs(printed.q - printed_linear), axis=0)),
        tracking_derived=_pair(np.max(np.abs(derived.q - derived_linear), axis=0)),
        torque_departure=_pair(np.max(np.abs(printed.tau - derived.tau), axis=0)),
    )


MANEUVERS: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = (
    (PAPER_Q0, PAPER_QD),
    (ASYMMETRIC_Q0, ASYMMETRIC_QD),
)
"""The ablation's maneuvers (q0, qd) [rad]: the paper's, then the asymmetric one."""


def paper_and_asymmetric(
    *, w0: float = PAPER_W0, gravity: float = 10.0, run: Runner = execute
) -> tuple[CoriolisAblation, CoriolisAblation]:
    """The ablation on the paper's maneuver, then on the asymmetric one (``ASYMMETRIC_*``)."""
    paper, asymmetric = (
        coriolis_ablation(q0, qd, w0=w0, gravity=gravity, run=run) for q0, qd in MANEUVERS
    )
    return paper, asymmetric

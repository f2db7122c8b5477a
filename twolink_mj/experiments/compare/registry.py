"""The comparison's controllers by name, and the tuning shared by the runs of a comparison.

Controllers (``CONTROLLERS``):

* ``one_step``: the paper's one-step MPC (w0 = 4 rad/s, ζ = √2/2), torque clipped;
* ``mpc_n1``: the same one-step problem as a QP with the torque box as constraints;
* ``mpc``: the N-step MPC with control horizon Nu, box frozen at the current state;
* ``mpc_pred``: the same, box predicted along the previous plan;
* ``lq``: LQ on the linearized arm, clipped;
* ``ct_pd``: computed-torque PD (critically damped), clipped;
* ``nmpc``: nonlinear MPC on the full dynamics (CasADi + IPOPT, or FATROP with
  ``CompareSettings.nmpc.solver``), at its own period;
* ``nmpc_sqp``: the same problem solved by CasADi's SQP method with qrqp;
* ``one_step_of``: the paper's one-step law minus a disturbance observer's d̂ (offset-free);
* ``one_step_of_ao``: the same, angles only: θ and θ̇ from the observer;
* ``mpc_of``: the N-step MPC on θ̈ = v + d̂, its target shifted to v = -d̂ (offset-free);
* ``lqi``: LQ with integral action, conditional integration.

On a tracking task (a maneuver with a reference) each of the first eight runs its tracking
version (:mod:`twolink_mj.control.tracking`): the one-step law and the clipped baselines
with the feed-forward θ̈d, the MPCs with the reference previewed over the horizon, the NMPC
with the reference in its cost. The offset-free controllers have none and skip such tasks.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from twolink_mj.control.baselines import computed_torque_pd, lq_controller, one_step_clipped
from twolink_mj.control.design import JointDesign
from twolink_mj.control.mpc_problem import MPCSpec
from twolink_mj.control.mpc_qp import QP_SOLVERS, ConstrainedMPC, QPSolverName
from twolink_mj.control.nmpc import NMPCSpec, NonlinearMPC
from twolink_mj.control.offset_free import LQIController, OffsetFreeMPC, one_step_offset_free
from twolink_mj.control.reference import Reference
from twolink_mj.control.tracking import (
    PreviewMPC,
    ct_pd_tracking,
    lq_tracking,
    one_step_tracking,
)
from twolink_mj.control.tracking_nmpc import TrackingNMPC
from twolink_mj.errors import ConfigError
from twolink_mj.experiments.compare.maneuvers import Maneuver
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.torque_box import TorqueLimits
from twolink_mj.runs.config import paper_joints
from twolink_mj.sim.metrics import BAND_REFERENCES, BandReference
from twolink_mj.validate import positive

# The multi-step MPC of the comparison: a 1 s horizon of 50 ms steps, three moves. Tuned so that
# without limits it is about as fast and uses about as much torque as the paper's design
# (settles in 0.77 s vs 0.73 s, peak 143 vs 120 N m on the paper's maneuver).
DEFAULT_MPC = MPCSpec(
    horizon=20, control_horizon=3, step=0.05, q_e=1.0, q_d=0.02, p_e=1.0, p_d=0.02, r=3e-3
)
DEFAULT_LIMITS: tuple[float | None, ...] = (50.0, 100.0, 200.0, None)
DEFAULT_DURATION = 4.0


@dataclasses.dataclass(frozen=True)
class CompareSettings:
    """Tuning shared by the runs of one comparison.

    Attributes:
        joints: the paper's one-step design of each joint (``one_step``, ``mpc_n1``).
        mpc: the multi-step MPC (``mpc``, ``mpc_pred``).
        nmpc: the nonlinear MPC (``nmpc``; its ``solver`` picks IPOPT or FATROP).
        qp_solver: the QP solver of the constrained MPCs (``mpc_n1``, ``mpc``, ``mpc_pred``,
            ``mpc_of`` and their tracking versions): ``"daqp"`` or ``"osqp"``.
        duration: simulated time of each run [s].
        band: settling band, relative.
        band_reference: what the band is relative to.
    """

    joints: tuple[JointDesign, JointDesign] = dataclasses.field(default_factory=paper_joints)
    mpc: MPCSpec = DEFAULT_MPC
    nmpc: NMPCSpec = dataclasses.field(default_factory=NMPCSpec)
    qp_solver: QPSolverName = "daqp"
    duration: float = DEFAULT_DURATION
    band: float = 0.05
    band_reference: BandReference = "step"

    def __post_init__(self) -> None:
        positive("duration", self.duration)
        positive("band", self.band)
        if self.qp_solver not in QP_SOLVERS:
            raise ConfigError(f"qp_solver = {self.qp_solver!r}; valid: {QP_SOLVERS}")
        if self.band_reference not in BAND_REFERENCES:
            raise ConfigError(f"band_reference = {self.band_reference!r}; valid: {BAND_REFERENCES}")

    def as_dict(self) -> dict[str, object]:
        """JSON-ready form."""
        return {
            "joints": [j.as_dict() for j in self.joints],
            "mpc": self.mpc.as_dict(),
            "nmpc": self.nmpc.as_dict(),
            "qp_solver": self.qp_solver,
            "duration_s": self.duration,
            "band": self.band,
            "band_reference": self.band_reference,
        }


# A factory returns a controller of the simulation's protocol that also keeps a ``log``.
ControllerFactory = Callable[[ArmParams, Maneuver, "TorqueLimits | None", CompareSettings], Any]
# A tracking factory gets the task's reference instead of the maneuver.
TrackingFactory = Callable[[ArmParams, Reference, "TorqueLimits | None", CompareSettings], Any]


@dataclasses.dataclass(frozen=True)
class ControllerEntry:
    """A controller of the comparison.

    Attributes:
        name: short name.
        description: one line.
        build: makes the controller for (params, maneuver, limits, settings).
        period: its control period [s] given (settings, timestep); None means every step.
        track: makes its tracking version for (params, reference, limits, settings); None if
            it has none.
    """

    name: str
    description: str
    build: ControllerFactory
    period: Callable[[CompareSettings], float] | None = None
    track: TrackingFactory | None = None


def _nmpc_period(settings: CompareSettings) -> float:
    return settings.nmpc.period


CONTROLLERS: dict[str, ControllerEntry] = {
    e.name: e
    for e in (
        ControllerEntry(
            "one_step",
            "paper's one-step MPC, torque clipped",
            lambda p, m, lim, s: one_step_clipped(p, s.joints, m.q_target, tau_max=lim),
            track=lambda p, r, lim, s: one_step_tracking(p, s.joints, r, tau_max=lim),
        ),
        ControllerEntry(
            "mpc_n1",
            "paper's one-step MPC as a QP with the torque box",
            lambda p, m, lim, s: ConstrainedMPC(
                p, MPCSpec.paper(s.joints[0]), m.q_target, tau_max=lim, qp_solver=s.qp_solver
            ),
            track=lambda p, r, lim, s: PreviewMPC(
                p, MPCSpec.paper(s.joints[0]), r, tau_max=lim, qp_solver=s.qp_solver
            ),
        ),
        ControllerEntry(
            "mpc",
            "N-step MPC, box frozen at the current state",
            lambda p, m, lim, s: ConstrainedMPC(
                p, s.mpc, m.q_target, tau_max=lim, qp_solver=s.qp_solver
            ),
            track=lambda p, r, lim, s: PreviewMPC(p, s.mpc, r, tau_max=lim, qp_solver=s.qp_solver),
        ),
        ControllerEntry(
            "mpc_pred",
            "N-step MPC, box along the predicted trajectory",
            lambda p, m, lim, s: ConstrainedMPC(
                p, s.mpc, m.q_target, tau_max=lim, constraints="predicted", qp_solver=s.qp_solver
            ),
            track=lambda p, r, lim, s: PreviewMPC(
                p, s.mpc, r, tau_max=lim, constraints="predicted", qp_solver=s.qp_solver
            ),
        ),
        ControllerEntry(
            "lq",
            "LQ on the linearized arm, clipped",
            lambda p, m, lim, s: lq_controller(p, m.q_target, tau_max=lim),
            track=lambda p, r, lim, s: lq_tracking(p, r, tau_max=lim),
        ),
        ControllerEntry(
            "ct_pd",
            "computed-torque PD (critically damped), clipped",
            lambda p, m, lim, s: computed_torque_pd(p, m.q_target, tau_max=lim),
            track=lambda p, r, lim, s: ct_pd_tracking(p, r, tau_max=lim),
        ),
        ControllerEntry(
            "nmpc",
            "nonlinear MPC, CasADi + IPOPT (or FATROP) multiple shooting",
            lambda p, m, lim, s: NonlinearMPC(p, m.q_target, spec=s.nmpc, tau_max=lim),
            period=_nmpc_period,
            track=lambda p, r, lim, s: TrackingNMPC(p, r, spec=s.nmpc, tau_max=lim),
        ),
        ControllerEntry(
            "nmpc_sqp",
            "nonlinear MPC, CasADi SQP (qrqp) multiple shooting",
            lambda p, m, lim, s: NonlinearMPC(
                p, m.q_target, spec=dataclasses.replace(s.nmpc, solver="sqp"), tau_max=lim
            ),
            period=_nmpc_period,
            track=lambda p, r, lim, s: TrackingNMPC(
                p, r, spec=dataclasses.replace(s.nmpc, solver="sqp"), tau_max=lim
            ),
        ),
        ControllerEntry(
            "one_step_of",
            "paper's one-step MPC minus the observer's disturbance, clipped",
            lambda p, m, lim, s: one_step_offset_free(p, s.joints, m.q_target, tau_max=lim),
        ),
        ControllerEntry(
            "one_step_of_ao",
            "offset-free one-step MPC, angles only (θ, θ̇ from the observer)",
            lambda p, m, lim, s: one_step_offset_free(
                p, s.joints, m.q_target, tau_max=lim, feedback="observer"
            ),
        ),
        ControllerEntry(
            "mpc_of",
            "offset-free N-step MPC, target shifted by the observer's disturbance",
            lambda p, m, lim, s: OffsetFreeMPC(
                p, s.mpc, m.q_target, tau_max=lim, qp_solver=s.qp_solver
            ),
        ),
        ControllerEntry(
            "lqi",
            "LQ with integral action, conditional integration, clipped",
            lambda p, m, lim, s: LQIController(p, m.q_target, tau_max=lim),
        ),
    )
}

"""The nonlinear MPC with the reference in its cost: θd, θ̇d at every shooting node.

The problem is :mod:`twolink_mj.control.nmpc`'s, with the set point replaced by the
reference previewed at the nodes and the torque weighted about the reference's inverse
dynamics τd = M θ̈d + C + G on the nominal model (see :class:`TrackingNMPC`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from twolink_mj.control.nmpc import NMPCSpec, NonlinearMPC
from twolink_mj.control.reference import Reference
from twolink_mj.control.tracking import check_reference, reference_start
from twolink_mj.plant.dynamics import inverse_dynamics
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.torque_box import TauMax

Array = NDArray[np.float64]


class TrackingNMPC(NonlinearMPC):
    """The nonlinear MPC with the reference in its cost, torque bounds as today.

    Stage k = 1..N weighs ‖θ_k - θd(t + kδ)‖² and ‖θ̇_k - θ̇d(t + kδ)‖² (``q_e``, ``q_d``;
    ``p_e``, ``p_d`` at N), interval k = 0..N-1 weighs ``r`` ‖τ_k - τd(t + kδ)‖² with
    τd = M θ̈d + C + G of the reference on the nominal model (the torque that tracks it
    exactly), which leaves no offset on the move as G(θd) leaves none at a set point.

    Attributes:
        reference: θd(t) and its derivatives.
    """

    def __init__(
        self,
        params: ArmParams,
        reference: Reference,
        *,
        spec: NMPCSpec | None = None,
        tau_max: TauMax = None,
    ) -> None:
        self.reference = check_reference(reference)
        super().__init__(params, reference_start(self.reference), spec=spec, tau_max=tau_max)

    def _build(self) -> None:
        s = self.spec
        n = s.horizon
        # x0 (4), then per node k = 1..N θd, θ̇d (4), then per interval τd (2).
        par = self._sym.sym("p", 4 + 4 * n + 2 * n)

        def stage(k: int) -> tuple[Any, Any, Any]:
            ref = par[4 + 4 * k : 8 + 4 * k]
            return ref[0:2], ref[2:4], par[4 + 4 * n + 2 * k : 6 + 4 * n + 2 * k]

        self._shooting(par, stage)
        self._offsets = s.step * np.arange(n + 1)

    def _parameters(self, t: float, x0: Array) -> Array:
        """x0, θd and θ̇d at the nodes, τd over the intervals."""
        r, rd, rdd = self.reference.sample(t + self._offsets)
        tau_ref = inverse_dynamics(self.params, r[:-1], rd[:-1], rdd[:-1])
        self.q_target = (float(r[0, 0]), float(r[0, 1]))
        nodes = np.concatenate((r[1:], rd[1:]), axis=1).reshape(-1)
        return np.concatenate((x0, nodes, tau_ref.reshape(-1)))

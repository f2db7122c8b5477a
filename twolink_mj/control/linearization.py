"""Feedback linearization on floats: M(q), C(q, q̇) + G(q), and τ = M v + C + G (eq. 8).

The float path is what controllers call once per control period on plain floats, over the one
implementation :func:`twolink_mj.plant.dynamics.float_terms`; it is tested against the batched
dynamics and against MuJoCo.
"""

from __future__ import annotations

from twolink_mj.control.protocol import TorqueFn
from twolink_mj.plant.dynamics import CoriolisVariant, float_inverse_dynamics, float_terms
from twolink_mj.plant.params import ArmParams


def linearizing_torque_fn(p: ArmParams, variant: CoriolisVariant = "lagrangian") -> TorqueFn:
    """τ = M(q) v + C(q, q̇) + G(q) on floats (eq. 8): :func:`dynamics.float_inverse_dynamics`.

    Bit-identical to ``M v + bias`` over :func:`dynamics.float_terms` (tested), in one call.
    """
    return float_inverse_dynamics(p, variant)


class ArmTerms:
    """M(q) and the bias C(q, q̇) + G(q) of the arm on plain floats (Lagrangian C).

    Attributes:
        params: the arm's nominal parameters.
        torque: τ = M(q) v + C(q, q̇) + G(q) [N m], the simulation's ``linearizing_torque``.
    """

    def __init__(self, params: ArmParams) -> None:
        self.params = params
        self._terms = float_terms(params)
        self.torque = linearizing_torque_fn(params)

    def __call__(
        self, q1: float, q2: float, w1: float, w2: float
    ) -> tuple[float, float, float, float, float]:
        """(M11, M12, M22 [kg m^2], bias1, bias2 [N m]) at angles [rad] and rates [rad/s]."""
        return self._terms(q1, q2, w1, w2)

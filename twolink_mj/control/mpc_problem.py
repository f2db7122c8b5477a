"""The N-step MPC problem on the feedback-linearized arm, condensed to a QP in the moves.

Each joint is a double integrator in the error state ξ = (θ - θd, θ̇). :class:`MPCSpec` holds the
horizon N, the control horizon Nu, the step δ and the weights; :func:`prediction_matrices` the
condensed prediction X = S_x ξ_0 + S_u z. The QP is min ½ zᵀ P z + qᵀ z with P = 2 H ⊗ I₂:
exactly J, not J/2. With N = Nu = 1 it is the paper's eq. 15 (:meth:`MPCSpec.paper`). The
derivation is in ``docs/controllers.md`` ("The N-step MPC problem").
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from twolink_mj.control.design import JointDesign
from twolink_mj.errors import ConfigError
from twolink_mj.validate import non_negative, positive, whole

Array = NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class MPCSpec:
    """Horizon and weights of the multi-step MPC, shared by both joints.

    Attributes:
        horizon: prediction horizon N [steps], >= 1.
        control_horizon: control horizon Nu [steps], 1 <= Nu <= N.
        step: prediction step δ [s], > 0.
        q_e: weight of e² at steps 1..N-1 [1/rad^2].
        q_d: weight of ė² at steps 1..N-1 [s^2/rad^2].
        p_e: weight of e² at step N [1/rad^2].
        p_d: weight of ė² at step N [s^2/rad^2].
        r: weight of v² for each move [s^4/rad^2].
    """

    horizon: int
    control_horizon: int
    step: float
    q_e: float = 0.0
    q_d: float = 0.0
    p_e: float = 1.0
    p_d: float = 0.0
    r: float = 0.0

    def __post_init__(self) -> None:
        for name in ("horizon", "control_horizon"):
            object.__setattr__(self, name, whole(f"MPC {name}", getattr(self, name)))
        if self.control_horizon > self.horizon:
            raise ConfigError(
                f"control horizon Nu = {self.control_horizon} must be <= the prediction "
                f"horizon N = {self.horizon}"
            )
        positive("MPC step", self.step)
        for name in ("q_e", "q_d", "p_e", "p_d", "r"):
            non_negative(f"MPC weight {name}", getattr(self, name))

    @classmethod
    def paper(cls, design: JointDesign) -> MPCSpec:
        """The paper's one-step problem: N = Nu = 1, δ = h, J = e² + ρ ė² at t + h."""
        if not np.isfinite(design.h) or not np.isfinite(design.rho):
            raise ConfigError(
                "the paper's MPC needs a design with a finite horizon h and weight rho"
            )
        return cls(horizon=1, control_horizon=1, step=design.h, p_e=1.0, p_d=design.rho)

    def as_dict(self) -> dict[str, float | int]:
        """All fields, for manifests and tables."""
        return dataclasses.asdict(self)


def prediction_matrices(spec: MPCSpec) -> tuple[Array, Array]:
    """S_x (2N, 2) and S_u (2N, Nu) with X = S_x ξ_0 + S_u z for one joint.

    Row 2(k-1) of X is the error angle θ_k - θd [rad], row 2(k-1)+1 the rate θ̇_k [rad/s],
    for k = 1..N; z holds the joint's Nu moves [rad/s^2].
    """
    n, nu, d = spec.horizon, spec.control_horizon, spec.step
    a = np.array([[1.0, d], [0.0, 1.0]])
    b = np.array([0.5 * d * d, d])
    sx = np.zeros((2 * n, 2))
    su = np.zeros((2 * n, nu))
    x_free = np.eye(2)
    x_move = np.zeros((2, nu))
    for k in range(n):
        x_free = a @ x_free
        x_move = a @ x_move
        x_move[:, min(k, nu - 1)] += b
        sx[2 * k : 2 * k + 2] = x_free
        su[2 * k : 2 * k + 2] = x_move
    return sx, su


@dataclasses.dataclass(frozen=True)
class CondensedProblem:
    """The condensed MPC of :class:`MPCSpec` for both joints.

    Attributes:
        spec: horizon and weights.
        sx: free response of one joint's predicted errors, (2N, 2).
        su: forced response of one joint's predicted errors, (2N, Nu).
        hessian: H of one joint, (Nu, Nu), positive definite.
        cross: G of one joint, (Nu, 2).
        gain: K = H⁻¹ G of one joint, (Nu, 2): the unconstrained moves are z_j = -K ξ_j.
        qp_hessian: P = 2 H ⊗ I₂ of the interleaved QP, (2Nu, 2Nu).
    """

    spec: MPCSpec
    sx: Array
    su: Array
    hessian: Array
    cross: Array
    gain: Array
    qp_hessian: Array

    @classmethod
    def build(cls, spec: MPCSpec) -> CondensedProblem:
        """Condense ``spec``.

        Raises:
            ConfigError: if the weights leave H singular (for instance all weights zero).
        """
        sx, su = prediction_matrices(spec)
        n = spec.horizon
        diag = np.empty(2 * n)
        diag[0::2] = spec.q_e
        diag[1::2] = spec.q_d
        diag[-2:] = (spec.p_e, spec.p_d)
        hessian = su.T @ (diag[:, None] * su) + spec.r * np.eye(spec.control_horizon)
        cross = su.T @ (diag[:, None] * sx)
        try:
            chol = np.linalg.cholesky(hessian)
        except np.linalg.LinAlgError:
            chol = None
        if chol is None or np.min(np.diag(chol)) <= 1e-12 * max(1.0, float(np.max(np.diag(chol)))):
            raise ConfigError(
                f"MPC weights {spec.as_dict()} leave the QP Hessian singular: every move must "
                "reach a weighted error (give p_e or p_d > 0 at N, or r > 0)"
            )
        gain = np.asarray(np.linalg.solve(hessian, cross), dtype=float)
        return cls(
            spec=spec,
            sx=sx,
            su=su,
            hessian=hessian,
            cross=cross,
            gain=gain,
            qp_hessian=np.asarray(2.0 * np.kron(hessian, np.eye(2)), dtype=float),
        )

    @property
    def n_moves(self) -> int:
        """Number of QP variables, 2 Nu."""
        return 2 * self.spec.control_horizon

    def gradient(self, xi1: Array, xi2: Array) -> Array:
        """Q = 2 G ξ_j, interleaved, for the error states ξ_j = (θj - θdj, θ̇j); (2Nu,)."""
        q = np.empty(self.n_moves)
        q[0::2] = 2.0 * (self.cross @ xi1)
        q[1::2] = 2.0 * (self.cross @ xi2)
        return q

    def unconstrained(self, xi1: Array, xi2: Array) -> Array:
        """The unconstrained optimum z = -P⁻¹ q, interleaved [rad/s^2], (2Nu,)."""
        z = np.empty(self.n_moves)
        z[0::2] = -(self.gain @ xi1)
        z[1::2] = -(self.gain @ xi2)
        return z

    def first_move_gains(self) -> tuple[float, float, float]:
        """(k1, k2, k3) of the unconstrained first move v_0 = k3 θd - k1 θ - k2 θ̇."""
        k1, k2 = float(self.gain[0, 0]), float(self.gain[0, 1])
        return k1, k2, k1

    def predict(self, xi: Array, moves: Array) -> Array:
        """Predicted error states of one joint, rows k = 1..N of (θ_k - θd, θ̇_k); (N, 2).

        Args:
            xi: the joint's error state now, (2,).
            moves: the joint's Nu moves [rad/s^2], (Nu,).
        """
        return (self.sx @ xi + self.su @ moves).reshape(self.spec.horizon, 2)

    def cost(self, xi1: Array, xi2: Array, z: Array) -> float:
        """J of both joints for interleaved moves z, from the predictions (not from P, q)."""
        spec = self.spec
        total = spec.r * float(z @ z)
        for xi, moves in ((xi1, z[0::2]), (xi2, z[1::2])):
            x = self.predict(xi, moves)
            total += spec.q_e * float(np.sum(x[:-1, 0] ** 2)) + spec.q_d * float(
                np.sum(x[:-1, 1] ** 2)
            )
            total += spec.p_e * float(x[-1, 0] ** 2) + spec.p_d * float(x[-1, 1] ** 2)
        return total

    def rate_rows(self) -> Array:
        """Rows of S_u that give the predicted rates θ̇_1..θ̇_N of one joint, (N, Nu)."""
        return self.su[1::2]

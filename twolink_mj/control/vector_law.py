"""The closed-form controllers over N arms at once: one numpy evaluation per control instant.

Every closed-form controller of the project is the same law (:mod:`~twolink_mj.control.baselines`,
:mod:`~twolink_mj.control.paper_mpc`):

    v = k3 θd - k1 θ - k2 θ̇           (per joint)
    τ = M̂(θ) v + Ĉ(θ, θ̇) + Ĝ(θ)       (on each controller's nominal model)

then, for a :class:`~twolink_mj.control.baselines.LinearLawController` with a torque box, τ
clipped to the box and v replaced by the v the clipped τ realizes, M̂⁻¹ (τ_clipped - Ĉ - Ĝ).
:class:`VectorLaw` holds each arm's gains, target, box and nominal constants as (N,) arrays and
does the float code's operations in the float code's order
(:func:`twolink_mj.plant.dynamics.float_inverse_dynamics`, :mod:`~twolink_mj.control.saturation`),
so it agrees with the scalar controllers to round-off (numpy's sin and cos may differ from
``math``'s in the last bit).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from twolink_mj.control.baselines import LinearLawController
from twolink_mj.control.paper_mpc import FeedbackLinearizedMPC
from twolink_mj.errors import ConfigError
from twolink_mj.plant.dynamics import _float_constants

Array = NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class VectorLaw:
    """The linear law and its linearizing torque for N arms; row i is arm i.

    Attributes:
        k1: position gains [1/s^2], (N, 2).
        k2: velocity gains [1/s], (N, 2).
        r: the reference terms k3 θd [rad/s^2], (N, 2).
        consts: (a, b, d, g1, g2) of each nominal model (see ``dynamics._float_constants``):
            M11 = a + 2 b cos θ2, M12 = d + b cos θ2, M22 = d [kg m^2], g1, g2 [N m], (5, N).
        printed: the arm's controller uses the paper's printed Coriolis vector, (N,).
        tau_max: torque box [N m], (N, 2); ``inf`` where the controller does not clip.
        clipped: the arm's controller clips to its box, (N,).
        q_target: each controller's desired angles θd [rad], (N, 2).
    """

    k1: Array
    k2: Array
    r: Array
    consts: Array
    printed: NDArray[np.bool_]
    tau_max: Array
    clipped: NDArray[np.bool_]
    q_target: Array

    def __post_init__(self) -> None:
        n = self.k1.shape[0]
        shapes = {
            "k1": (n, 2),
            "k2": (n, 2),
            "r": (n, 2),
            "consts": (5, n),
            "printed": (n,),
            "tau_max": (n, 2),
            "clipped": (n,),
            "q_target": (n, 2),
        }
        for name, shape in shapes.items():
            if getattr(self, name).shape != shape:
                raise ConfigError(f"VectorLaw.{name} must have shape {shape}")

    @property
    def n(self) -> int:
        """Number of arms."""
        return int(self.k1.shape[0])

    @classmethod
    def of(cls, controllers: Sequence[object]) -> VectorLaw | None:
        """The law of each controller, or None if one of them is not closed-form.

        Closed-form: a :class:`LinearLawController` (``one_step``, ``lq``, ``ct_pd``) or a
        :class:`FeedbackLinearizedMPC`, of exactly those classes (a subclass may change the law).
        """
        rows = [_row(c) for c in controllers]
        if not rows or any(r is None for r in rows):
            return None
        k1, k2, r, consts, printed, tau_max, clipped, target = zip(*rows, strict=True)
        return cls(
            k1=np.array(k1, dtype=float),
            k2=np.array(k2, dtype=float),
            r=np.array(r, dtype=float),
            consts=np.array(consts, dtype=float).T.copy(),
            printed=np.array(printed, dtype=bool),
            tau_max=np.array(tau_max, dtype=float),
            clipped=np.array(clipped, dtype=bool),
            q_target=np.array(target, dtype=float),
        )

    def take(self, index: Sequence[int] | NDArray[np.intp]) -> VectorLaw:
        """The law of the arms ``index``, in that order."""
        i = np.asarray(index, dtype=np.intp)
        return VectorLaw(
            self.k1[i],
            self.k2[i],
            self.r[i],
            self.consts[:, i],
            self.printed[i],
            self.tau_max[i],
            self.clipped[i],
            self.q_target[i],
        )

    def __call__(self, q: Array, qdot: Array) -> tuple[Array, Array]:
        """τ [N m] and the realized v [rad/s^2] at measured angles [rad] and rates [rad/s].

        Args:
            q: angles, (N, 2).
            qdot: rates, (N, 2).

        Returns:
            (τ, v), (N, 2) each: what the scalar controllers' ``control`` returns.
        """
        q1, q2, w1, w2 = q[:, 0], q[:, 1], qdot[:, 0], qdot[:, 1]
        a, b, d4, g1, g2 = self.consts
        v1 = self.r[:, 0] - self.k1[:, 0] * q1 - self.k2[:, 0] * w1
        v2 = self.r[:, 1] - self.k1[:, 1] * q2 - self.k2[:, 1] * w2
        bc = b * np.cos(q2)
        h = b * np.sin(q2)
        g_2 = -g2 * np.sin(q1 + q2)
        m11 = a + 2.0 * bc
        m12 = d4 + bc
        if self.printed.any():
            c_1 = -h * (2.0 * w1 * w2 + np.where(self.printed, w1 * w1, w2 * w2))
            c_2 = np.where(self.printed, -h * w1 * w2, h * w1 * w1)
        else:
            c_1 = -h * (2.0 * w1 * w2 + w2 * w2)
            c_2 = h * w1 * w1
        bias1 = c_1 - g1 * np.sin(q1) + g_2
        bias2 = c_2 + g_2
        tau = np.empty_like(q)
        v = np.empty_like(q)
        tau1 = m11 * v1 + m12 * v2 + bias1
        tau2 = m12 * v1 + d4 * v2 + bias2
        if not self.clipped.any():
            tau[:, 0], tau[:, 1], v[:, 0], v[:, 1] = tau1, tau2, v1, v2
            return tau, v
        lim1, lim2 = self.tau_max[:, 0], self.tau_max[:, 1]
        c1 = np.minimum(np.maximum(tau1, -lim1), lim1)
        c2 = np.minimum(np.maximum(tau2, -lim2), lim2)
        hit = self.clipped & ((c1 != tau1) | (c2 != tau2))
        tau[:, 0], tau[:, 1], v[:, 0], v[:, 1] = c1, c2, v1, v2
        if hit.any():
            # saturation.realized_v, on the arms whose torque was clipped
            r1, r2 = c1[hit] - bias1[hit], c2[hit] - bias2[hit]
            m11h, m12h, m22h = m11[hit], m12[hit], d4[hit]
            det = m11h * m22h - m12h * m12h
            v[hit, 0] = (m22h * r1 - m12h * r2) / det
            v[hit, 1] = (m11h * r2 - m12h * r1) / det
        return tau, v


def vectorize(controllers: Sequence[object]) -> VectorLaw | None:
    """:meth:`VectorLaw.of`: the controllers as one law, or None if one is not closed-form."""
    return VectorLaw.of(controllers)


Row = tuple[
    tuple[float, float],
    tuple[float, float],
    tuple[float, float],
    tuple[float, float, float, float, float],
    bool,
    tuple[float, float],
    bool,
    tuple[float, float],
]


def _row(c: object) -> Row | None:
    """One controller's gains, reference terms, constants, variant and box; None if not ours."""
    if type(c) is LinearLawController:
        (a1, a2, a3), (b1, b2, b3) = c.gains
        d1, d2 = c.q_target
        box = (np.inf, np.inf) if c.limits is None else c.limits.tau_max
        return (
            (a1, b1),
            (a2, b2),
            (a3 * d1, b3 * d2),
            _float_constants(c.params),
            False,
            box,
            c.limits is not None,
            (d1, d2),
        )
    if type(c) is FeedbackLinearizedMPC:
        j1, j2 = c.joints
        d1, d2 = c.q_target
        printed = c.coriolis == "printed"
        r = (j1.k3 * d1, j2.k3 * d2)
        return (
            (j1.k1, j2.k1),
            (j1.k2, j2.k2),
            r,
            _float_constants(c.params),
            printed,
            (np.inf, np.inf),
            False,
            (d1, d2),
        )
    return None

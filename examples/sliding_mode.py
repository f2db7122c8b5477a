"""A boundary-layer sliding-mode controller, scalar and batch: a user's controller for the testbed.

The law, per joint i, on the controller's nominal model (M̂, Ĉ, Ĝ of the point-mass arm)::

    e = θ - θd,   s = θ̇ + λ e                       (sliding variable [rad/s])
    v = -λ θ̇ - k sat(s / φ)                          (synthetic acceleration [rad/s^2])
    τ = clip(M̂(θ) v + Ĉ(θ, θ̇) + Ĝ(θ), ±τmax)         (torque [N m])

sat is the unit saturation: inside the boundary layer |s| < φ the law is a PD with
kp = k λ / φ and kd = λ + k / φ (the defaults: 40 1/s^2 and 14 1/s), outside it drives s to
zero at a bounded rate k. The derivation is in docs/benchmark-your-controller.md.

The module gives the testbed's one factory signature::

    sliding_mode(model, target, limits, run, *, lam=4.0, k=10.0, phi=1.0) -> SlidingMode

so that every command takes it by file path:

    twolink compare --controllers one_step,mpc,mpc_of,smc=examples/sliding_mode.py:sliding_mode

:class:`SlidingMode` has both protocols: ``reset``/``control`` on floats (``math``), and
``reset_batch``/``control_batch`` on (N, 2) arrays (numpy), which the batch engine and
``twolink sweep`` use. Both do the same floating-point operations in the same order, so a
batch run equals the scalar run bit for bit.

Run ``python examples/sliding_mode.py`` for one run of each protocol, compared.
"""

from __future__ import annotations

import math

import numpy as np

from twolink_mj.control.factory import RunSettings, set_point
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.torque_box import TorqueLimits

LAM = 4.0  # λ [1/s]
K = 10.0  # reaching gain k [rad/s^2]
PHI = 1.0  # boundary layer φ [rad/s]


class SlidingMode:
    """The boundary-layer sliding-mode law (module docstring), on floats and on arrays.

    Attributes:
        q_target: desired angles θd [rad], (2,).
        lam: λ [1/s].
        k: reaching gain [rad/s^2].
        phi: boundary-layer width [rad/s].
        tau_max: torque box [N m], (2,), or None.
    """

    def __init__(
        self,
        model: ArmParams,
        q_target: tuple[float, float],
        tau_max: tuple[float, float] | None,
        *,
        lam: float = LAM,
        k: float = K,
        phi: float = PHI,
    ) -> None:
        if not (lam > 0 and k > 0 and phi > 0):
            raise ValueError(f"lam, k, phi = {lam}, {k}, {phi}: each must be > 0")
        self.q_target = (float(q_target[0]), float(q_target[1]))
        self.lam, self.k, self.phi = float(lam), float(k), float(phi)
        self.tau_max = tau_max
        m1, m2, l1, l2, g = model.m1, model.m2, model.l1, model.l2, model.g
        self._a = (m1 + m2) * l1 * l1 + m2 * l2 * l2  # M11 = a + 2 b cos θ2 [kg m^2]
        self._b = m2 * l1 * l2  # M12 = d + b cos θ2
        self._d = m2 * l2 * l2  # M22 = d
        self._g1 = (m1 + m2) * g * l1  # G1 = -g1 sin θ1 - g2 sin(θ1 + θ2) [N m]
        self._g2 = m2 * g * l2  # G2 = -g2 sin(θ1 + θ2)

    # -- the scalar protocol ---------------------------------------------------------------

    def reset(self, t0: float, q: tuple[float, float], qdot: tuple[float, float]) -> None:
        """Nothing to reset: the law keeps no state."""

    def control(
        self, t: float, q1: float, q2: float, w1: float, w2: float
    ) -> tuple[float, float, float, float]:
        """(τ1, τ2) [N m] and (v1, v2) [rad/s^2] at angles [rad] and rates [rad/s]."""
        lam, k, phi = self.lam, self.k, self.phi
        s1 = w1 + lam * (q1 - self.q_target[0])
        s2 = w2 + lam * (q2 - self.q_target[1])
        v1 = -lam * w1 - k * min(max(s1 / phi, -1.0), 1.0)
        v2 = -lam * w2 - k * min(max(s2 / phi, -1.0), 1.0)
        c2, s2_ = math.cos(q2), math.sin(q2)
        s12 = math.sin(q1 + q2)
        bc = self._b * c2
        h = self._b * s2_
        m11 = self._a + 2.0 * bc
        m12 = self._d + bc
        gg2 = self._g2 * s12
        bias1 = -h * (2.0 * w1 * w2 + w2 * w2) - self._g1 * math.sin(q1) - gg2
        bias2 = h * (w1 * w1) - gg2
        tau1 = m11 * v1 + m12 * v2 + bias1
        tau2 = m12 * v1 + self._d * v2 + bias2
        if self.tau_max is not None:
            tau1 = min(max(tau1, -self.tau_max[0]), self.tau_max[0])
            tau2 = min(max(tau2, -self.tau_max[1]), self.tau_max[1])
        return tau1, tau2, v1, v2

    # -- the batch protocol ----------------------------------------------------------------

    def reset_batch(self, t0: float, q: np.ndarray, qdot: np.ndarray) -> None:
        """Nothing to reset: the law keeps no state."""

    def control_batch(self, t: float, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """(τ1, τ2, v1, v2) of N arms, (N, 4), at angles [rad] and rates [rad/s], (N, 2)."""
        lam, k, phi = self.lam, self.k, self.phi
        q1, q2, w1, w2 = q[:, 0], q[:, 1], qdot[:, 0], qdot[:, 1]
        s1 = w1 + lam * (q1 - self.q_target[0])
        s2 = w2 + lam * (q2 - self.q_target[1])
        v1 = -lam * w1 - k * np.minimum(np.maximum(s1 / phi, -1.0), 1.0)
        v2 = -lam * w2 - k * np.minimum(np.maximum(s2 / phi, -1.0), 1.0)
        c2, s2_ = np.cos(q2), np.sin(q2)
        s12 = np.sin(q1 + q2)
        bc = self._b * c2
        h = self._b * s2_
        m11 = self._a + 2.0 * bc
        m12 = self._d + bc
        gg2 = self._g2 * s12
        bias1 = -h * (2.0 * w1 * w2 + w2 * w2) - self._g1 * np.sin(q1) - gg2
        bias2 = h * (w1 * w1) - gg2
        tau1 = m11 * v1 + m12 * v2 + bias1
        tau2 = m12 * v1 + self._d * v2 + bias2
        if self.tau_max is not None:
            tau1 = np.minimum(np.maximum(tau1, -self.tau_max[0]), self.tau_max[0])
            tau2 = np.minimum(np.maximum(tau2, -self.tau_max[1]), self.tau_max[1])
        return np.stack((tau1, tau2, v1, v2), axis=1)


def sliding_mode(
    model: ArmParams,
    target: object,
    limits: TorqueLimits | None,
    run: RunSettings,
    *,
    lam: float = LAM,
    k: float = K,
    phi: float = PHI,
) -> SlidingMode:
    """The testbed's factory: the law on the nominal ``model`` for a set point ``target``.

    Args:
        model: the nominal arm.
        target: θd [rad]; a moving reference is refused (this law regulates a set point).
        limits: the plant's torque box, or None.
        run: the run's period and timestep (the law is continuous: not used).
        lam: λ [1/s].
        k: reaching gain [rad/s^2].
        phi: boundary-layer width [rad/s].
    """
    del run
    qd = set_point(target, "sliding_mode")  # type: ignore[arg-type]
    return SlidingMode(model, qd, None if limits is None else limits.tau_max, lam=lam, k=k, phi=phi)


def main() -> None:
    """One run of each protocol on a heavier payload, compared bit for bit."""
    from twolink_mj.plant.builder import build_plant, nominal_params
    from twolink_mj.plant.perturbation import PlantPerturbation
    from twolink_mj.runs.config import PAPER_Q0, PAPER_QD
    from twolink_mj.sim.batch import simulate_batch
    from twolink_mj.sim.closed_loop import simulate
    from twolink_mj.sim.metrics import run_metrics
    from twolink_mj.sim.trajectory import InitialState

    limits = TorqueLimits((100.0, 100.0))
    plant = build_plant(perturbation=PlantPerturbation.parse("payload=0.5"), limits=limits)
    run = RunSettings(period=plant.opt.timestep, timestep=plant.opt.timestep)
    ctrl = sliding_mode(nominal_params(), PAPER_QD, limits, run)
    scalar = simulate(plant, ctrl, InitialState(PAPER_Q0), duration=3.0, target=PAPER_QD)
    batch = simulate_batch([plant], [ctrl], InitialState(PAPER_Q0), duration=3.0)[0]
    same = all(np.array_equal(getattr(scalar, a), getattr(batch, a)) for a in ("q", "tau"))
    for i, j in enumerate(run_metrics(scalar).joints, start=1):
        print(
            f"joint {i}: settles in {j.settling_time:.3f} s, overshoot {j.overshoot_pct:.2f} %, "
            f"final error {j.final_error:.2e} rad"
        )
    print(f"batch run equals the scalar run bit for bit: {same}")


if __name__ == "__main__":
    main()

"""Your own controller in the closed loop: PD with gravity compensation on the paper's maneuver.

The law, on the controller's nominal model (ArmParams read from ``models/twolink.xml``)::

    tau = Kp (qd - q) - Kd qdot + G_hat(q)

A controller is any object with ``reset(t0, q, qdot)`` and ``control(t, q1, q2, w1, w2)``
returning ``(tau1, tau2)`` [N m] (see ``twolink_mj.control.protocol``). This one is run for
4 s from q0 = (pi/2, -pi/2) to qd = (-pi/2, pi/2) [rad], and the script prints each joint's
settling time (±5 % of the step) [s], overshoot [%] and final error qd - q [rad].

Run it with ``python examples/own_controller.py``.
"""

from __future__ import annotations

import math

from twolink_mj.plant.dynamics import gravity
from twolink_mj.plant.mjcf import load_model
from twolink_mj.plant.params import ArmParams
from twolink_mj.runs.config import PAPER_Q0, PAPER_QD
from twolink_mj.sim.closed_loop import simulate
from twolink_mj.sim.metrics import RunMetrics, run_metrics
from twolink_mj.sim.trajectory import InitialState, Trajectory

KP = 100.0  # [N m / rad]
KD = 20.0  # [N m s / rad]
DURATION = 4.0  # [s]


class GravityCompensatedPD:
    """PD on each joint plus the nominal gravity torque G_hat(q).

    Attributes:
        params: the controller's nominal arm model.
        q_target: desired angles qd [rad].
        kp: proportional gain [N m / rad].
        kd: derivative gain [N m s / rad].
        resets: the (t0 [s], q [rad], qdot [rad/s]) of every ``reset`` call.
        times: the t [s] of every ``control`` call since the last ``reset``.
    """

    def __init__(
        self,
        params: ArmParams,
        q_target: tuple[float, float],
        kp: float = KP,
        kd: float = KD,
    ) -> None:
        self.params = params
        self.q_target = (float(q_target[0]), float(q_target[1]))
        self.kp = float(kp)
        self.kd = float(kd)
        self.resets: list[tuple[float, tuple[float, float], tuple[float, float]]] = []
        self.times: list[float] = []

    def reset(self, t0: float, q: tuple[float, float], qdot: tuple[float, float]) -> None:
        """Start a run at t0 [s] from q [rad], qdot [rad/s]; forgets the previous run's log."""
        self.resets.append((t0, (q[0], q[1]), (qdot[0], qdot[1])))
        self.times.clear()

    def control(self, t: float, q1: float, q2: float, w1: float, w2: float) -> tuple[float, float]:
        """Torques (tau1, tau2) [N m] at time t [s] for the measured angles and rates."""
        self.times.append(t)
        g1, g2 = gravity(self.params, (q1, q2)).tolist()
        tau1 = self.kp * (self.q_target[0] - q1) - self.kd * w1 + g1
        tau2 = self.kp * (self.q_target[1] - q2) - self.kd * w2 + g2
        return tau1, tau2


def run(
    duration: float = DURATION,
) -> tuple[GravityCompensatedPD, Trajectory, RunMetrics]:
    """Run the PD controller on the paper's maneuver; returns (controller, trajectory, metrics)."""
    model = load_model()
    controller = GravityCompensatedPD(ArmParams.from_model(model), PAPER_QD)
    traj = simulate(model, controller, InitialState(PAPER_Q0), duration=duration, target=PAPER_QD)
    return controller, traj, run_metrics(traj)


def main() -> None:
    """Run and print the metrics per joint."""
    _, traj, metrics = run()
    print(
        f"PD + gravity compensation, Kp = {KP:g} N m/rad, Kd = {KD:g} N m s/rad, {traj.t[-1]:g} s"
    )
    for i, m in enumerate(metrics.joints, start=1):
        ts = "never" if math.isnan(m.settling_time) else f"{m.settling_time:.3f}"
        print(
            f"joint {i}: settling time [s] = {ts}  overshoot [%] = {m.overshoot_pct:.3f}  "
            f"final error [rad] = {m.final_error:.3e}"
        )


if __name__ == "__main__":
    main()

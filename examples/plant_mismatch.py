"""The paper's controller on a plant it does not know: link 2's mass 1.5 kg, believed 1 kg.

The plant is the MJCF edited through :class:`mujoco.MjSpec` (``spec.body("link2").mass``);
the controller, :class:`~twolink_mj.control.paper_mpc.FeedbackLinearizedMPC` with the paper's
design (w0 = 4 rad/s, zeta = sqrt(2)/2), keeps the nominal parameters read from the unedited
model. Its feedback linearization then leaves a gravity residual that the one-step law has no
integral action against, so the arm settles off target. The script runs the paper's maneuver
for 20 s and prints the final error qd - q of each joint [rad], and checks that the recorded
tip is the *plant's* tip (MuJoCo's kinematics of the 1.5 kg model), not one computed from the
controller's model.

Run it with ``python examples/plant_mismatch.py``.
"""

from __future__ import annotations

import mujoco
import numpy as np

from twolink_mj.control.paper_mpc import FeedbackLinearizedMPC
from twolink_mj.plant.dynamics import forward_kinematics
from twolink_mj.plant.mjcf import compile_plant, load_model, plant_spec
from twolink_mj.plant.params import ArmParams
from twolink_mj.runs.config import PAPER_Q0, PAPER_QD, paper_joints
from twolink_mj.sim.closed_loop import simulate
from twolink_mj.sim.metrics import RunMetrics, run_metrics
from twolink_mj.sim.trajectory import InitialState, Trajectory

M2_PLANT = 1.5  # [kg]
DURATION = 20.0  # [s]


def mismatched_plant(m2: float = M2_PLANT) -> mujoco.MjModel:
    """The arm of ``models/twolink.xml`` with link 2's point mass set to ``m2`` [kg]."""
    spec = plant_spec()
    spec.body("link2").mass = m2
    return compile_plant(spec)


def nominal_params() -> ArmParams:
    """What the controller believes: the parameters of the unedited MJCF (m2 = 1 kg)."""
    return ArmParams.from_model(load_model())


def run(
    duration: float = DURATION,
) -> tuple[mujoco.MjModel, FeedbackLinearizedMPC, Trajectory, RunMetrics]:
    """Run the paper's controller on the mismatched plant; (plant, controller, traj, metrics)."""
    plant = mismatched_plant()
    controller = FeedbackLinearizedMPC(nominal_params(), paper_joints(), PAPER_QD)
    traj = simulate(plant, controller, InitialState(PAPER_Q0), duration=duration, target=PAPER_QD)
    return plant, controller, traj, run_metrics(traj)


def tip_by_mujoco(model: mujoco.MjModel, q: np.ndarray) -> np.ndarray:
    """Tip (x, z) [m] of ``model`` at angles q [rad], (n, 2), by ``mj_kinematics``."""
    data = mujoco.MjData(model)
    b2 = model.body("link2").id
    out = np.empty((len(q), 2))
    for i, qi in enumerate(q):
        data.qpos[:] = qi
        mujoco.mj_kinematics(model, data)
        out[i] = data.xipos[b2, [0, 2]]
    return out


def main() -> None:
    """Run, print the final errors and the tip check."""
    plant, controller, traj, metrics = run()
    print(
        f"plant m2 = {ArmParams.from_model(plant).m2:g} kg, "
        f"controller m2 = {controller.params.m2:g} kg, {traj.t[-1]:g} s"
    )
    for i, m in enumerate(metrics.joints, start=1):
        print(f"joint {i}: final error [rad] = {m.final_error:.6f}")
    rows = np.linspace(0, traj.n - 1, 5).astype(int)
    gap = np.max(np.abs(traj.tip[rows] - tip_by_mujoco(plant, traj.q[rows])))
    print(f"tip vs MuJoCo kinematics of the plant [m]: max difference = {gap:.1e}")
    _, tip_target = forward_kinematics(controller.params, PAPER_QD)
    miss = float(np.linalg.norm(traj.tip[-1] - tip_target))
    print(
        f"final tip (x, y) [m] = ({traj.tip[-1, 0]:.6f}, {traj.tip[-1, 1]:.6f}), "
        f"target ({tip_target[0]:.6f}, {tip_target[1]:.6f}), missed by {miss:.6f} m"
    )


if __name__ == "__main__":
    main()

"""Time each controller per call on the paper's maneuver, against a bare mj_step in the same run.

Every controller of ``twolink compare`` runs the paper's maneuver under a tight limit (50 N m by
default, where the constraints are active for a fifth of the calls) and without one; each
controller times its own ``control()`` calls. The median, the 99th percentile and the median of
the calls that needed a solver are printed, with their ratio to one bare ``mj_step`` of the same
model timed in the same process, and the two goals of issue 5: constrained MPC <= 50 µs median,
NMPC within its control period.

    python scripts/bench_controllers.py [--limit 50] [--duration 3] [--repeats 3]
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from twolink_mj.control.log import OK_STATUSES
from twolink_mj.experiments.catalog.controllers import CONTROLLERS, CompareSettings
from twolink_mj.experiments.catalog.maneuvers import MANEUVERS
from twolink_mj.experiments.compare.runner import run_one
from twolink_mj.plant.mjcf import load_model
from twolink_mj.plant.torque_box import TorqueLimits, limit_label


def bare_step_us(model: mujoco.MjModel, n_steps: int) -> float:
    data = mujoco.MjData(model)
    start = time.perf_counter()
    for _ in range(n_steps):
        mujoco.mj_step(model, data)
    return (time.perf_counter() - start) / n_steps * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--limit", type=float, default=50.0, help="tight torque limit [N m]")
    parser.add_argument("--duration", type=float, default=3.0, help="simulated time [s]")
    parser.add_argument("--repeats", type=int, default=3, help="runs per case; all calls pooled")
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    args = parser.parse_args()
    base = load_model()
    settings = CompareSettings(duration=args.duration)
    step_us = min(bare_step_us(base, 3000) for _ in range(5))
    print(f"bare mj_step: {step_us:.2f} µs/step (RK4, dt = {base.opt.timestep * 1e3:g} ms)")
    print(
        f"{'controller':10} {'τmax':>5} {'median µs':>10} {'p99 µs':>9} {'max µs':>9} "
        f"{'solver-call median µs':>22} {'calls':>6} {'period ms':>9} {'median/mj_step':>15}"
    )
    results: dict[tuple[str, str], tuple[float, float, float]] = {}
    for name in args.controllers.split(","):
        for limits in (TorqueLimits((args.limit, args.limit)), None):
            times, solver_times = [], []
            period = 0.0
            for _ in range(args.repeats):
                run = run_one(base, MANEUVERS["paper"], limits, name, settings)
                rec = run.record
                times.append(rec.compute_s)
                solver = np.array([s not in ("law", "inactive") for s in rec.status])
                solver_times.append(rec.compute_s[solver])
                period = run.trajectory.timestep * run.trajectory.control_every
                assert all(s in OK_STATUSES for s in rec.status), rec.status_counts()
            us = np.concatenate(times) * 1e6
            solver_us = np.concatenate(solver_times) * 1e6
            med, p99 = float(np.median(us)), float(np.percentile(us, 99))
            solver_med = f"{np.median(solver_us):.1f}" if solver_us.size else "—"
            results[(name, limit_label(limits))] = (med, p99, period)
            print(
                f"{name:10} {limit_label(limits):>5} {med:10.1f} {p99:9.1f} {us.max():9.1f} "
                f"{solver_med:>22} {us.size:6d} {period * 1e3:9g} {med / step_us:15.2f}"
            )
    lim = limit_label(TorqueLimits((args.limit, args.limit)))
    if ("mpc", lim) in results:
        med = results[("mpc", lim)][0]
        print(
            f"goal: constrained MPC (mpc, τmax {lim}) median {med:.1f} µs <= 50 µs: "
            f"{'met' if med <= 50 else 'NOT met'}"
        )
    if ("nmpc", lim) in results:
        med, p99, period = results[("nmpc", lim)]
        print(
            f"goal: NMPC (τmax {lim}) within its {period * 1e3:g} ms period: median "
            f"{med / 1e3:.2f} ms {'met' if med <= period * 1e6 else 'NOT met'}, p99 "
            f"{p99 / 1e3:.2f} ms {'met' if p99 <= period * 1e6 else 'NOT met'}"
        )


if __name__ == "__main__":
    main()

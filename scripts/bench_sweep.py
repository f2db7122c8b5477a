"""Time the batch engine: N perturbed plants under the paper's controller, in arm-steps per second.

All figures come from the same run, on the same plants (random masses, lengths, damping and
actuator gains; RK4, 1 ms), from the paper's initial state:

* the batch closed loop (:func:`twolink_mj.sim.batch.simulate_batch`: one MuJoCo model of N
  arms, the numpy law, the full record) against open-loop stepping of the same bank (goal
  >= 0.8x);
* the other engine measured, ``mujoco.batch.Batch`` with one model per simulation, closed loop
  (the same numpy law, sensordata recorded) and open loop;
* ``mujoco.rollout`` open loop, one thread, and today's sequential scalar loop
  (a few ``simulate`` runs, scaled), both on a shorter stretch;
* a user's vectorised controller, the sliding-mode example (``examples/sliding_mode.py``, its
  ``control_batch``), against the built-in ``one_step`` law on the same plants (goal >= 0.8x);
* one N-arm batch per worker process (goal >= 1e6 arm-steps/s on 2 cores);
* a 10,000-sample Monte Carlo of the paper's 3 s maneuver with one closed-form controller,
  ``twolink sweep`` end to end in a fresh interpreter, parquet included (goal <= 45 s).

The batch and open loops alternate, and each figure is the best of ``--repeats`` (other work
on the machine slows one run or another). The first run of a process also pays for faulting
the record in (about 0.4 GB for 1000 arms x 3 s; slow under transparent huge pages with
``defrag=madvise``); the engine keeps that memory for its next run
(``twolink_mj.sim.batch._RecordPool``), as a sweep's later batches reuse it. The first
(cold) closed-loop run is printed as well.

    python scripts/bench_sweep.py [--arms 1000] [--duration 3] [--workers 2] [--samples 10000]
        [--controller examples/sliding_mode.py:sliding_mode]
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import mujoco
import numpy as np
from mujoco import rollout

from twolink_mj.control.baselines import one_step_clipped
from twolink_mj.control.factory import RunSettings
from twolink_mj.control.paper_mpc import FeedbackLinearizedMPC
from twolink_mj.control.spec import resolve
from twolink_mj.control.vector_law import VectorLaw
from twolink_mj.plant.builder import build_plant, nominal_params
from twolink_mj.plant.mjcf import READOUT_SIZE
from twolink_mj.plant.perturbation import PlantPerturbation
from twolink_mj.runs.config import PAPER_Q0, PAPER_QD, paper_joints
from twolink_mj.sim.arm_bank import bank_of
from twolink_mj.sim.batch import simulate_batch
from twolink_mj.sim.closed_loop import simulate
from twolink_mj.sim.trajectory import InitialState

INITIAL = InitialState(PAPER_Q0)


def perturbed_plants(n: int, seed: int = 0) -> list[mujoco.MjModel]:
    """N plants with random masses, lengths, damping and gains (one option set: one bank)."""
    rng = np.random.default_rng(seed)
    plants = []
    for _ in range(n):
        values = {
            "mass1": rng.uniform(0.7, 1.3),
            "mass2": rng.uniform(0.7, 1.5),
            "length1": rng.uniform(0.9, 1.1),
            "length2": rng.uniform(0.9, 1.1),
            "damping1": rng.uniform(0.0, 0.2),
            "gain2": rng.uniform(-0.1, 0.1),
        }
        plants.append(build_plant(perturbation=PlantPerturbation.of(values)))
    return plants


def controllers(n: int) -> list[FeedbackLinearizedMPC]:
    """The paper's controller on the nominal model, one per plant."""
    return [FeedbackLinearizedMPC(nominal_params(), paper_joints(), PAPER_QD)] * n


def closed_loop(plants: list[mujoco.MjModel], duration: float) -> float:
    """Seconds of :func:`simulate_batch` on the plants."""
    ctrls = controllers(len(plants))
    start = time.perf_counter()
    simulate_batch(plants, ctrls, INITIAL, duration=duration)
    return time.perf_counter() - start


def batch_of_controller(plants: list[mujoco.MjModel], ctrl: object, duration: float) -> float:
    """Seconds of :func:`simulate_batch` with one controller object on every plant."""
    start = time.perf_counter()
    simulate_batch(plants, [ctrl] * len(plants), INITIAL, duration=duration, target=PAPER_QD)
    return time.perf_counter() - start


def user_against_one_step(
    plants: list[mujoco.MjModel], spec_text: str, duration: float, repeats: int
) -> tuple[float, float]:
    """Best seconds of (the user's controller, the built-in one_step), alternated."""
    nominal = nominal_params()
    dt = float(plants[0].opt.timestep)
    spec = resolve(spec_text)
    assert spec.factory is not None
    user = spec.factory(nominal, PAPER_QD, None, RunSettings(period=dt, timestep=dt))
    one_step = one_step_clipped(nominal, paper_joints(), PAPER_QD)
    mine, theirs = [], []
    for _ in range(repeats):
        mine.append(batch_of_controller(plants, user, duration))
        theirs.append(batch_of_controller(plants, one_step, duration))
    return min(mine), min(theirs)


def bank_open_loop(plants: list[mujoco.MjModel], n_steps: int) -> float:
    """Seconds of n_steps mj_step calls on the same bank, zero torque, no record."""
    model = bank_of(plants).model
    data = mujoco.MjData(model)
    data.qpos[:] = np.tile(PAPER_Q0, len(plants))
    start = time.perf_counter()
    for _ in range(n_steps):
        mujoco.mj_step(model, data)
    return time.perf_counter() - start


def batch_engine(plants: list[mujoco.MjModel], n_steps: int, *, closed: bool) -> float:
    """Seconds on ``mujoco.batch.Batch`` (one model per simulation), closed or open loop."""
    from mujoco import batch as mjbatch

    n = len(plants)
    engine = mjbatch.Batch(plants[0], n, nthread=1)
    engine.set_models(plants)
    qpos, qvel, ctrl = engine.bind("qpos"), engine.bind("qvel"), engine.bind("ctrl")
    sensors = engine.bind("sensordata")
    qpos[:] = PAPER_Q0
    law = VectorLaw.of(controllers(n))
    assert law is not None
    rec = np.empty((n_steps, n, READOUT_SIZE)) if closed else None
    start = time.perf_counter()
    for k in range(n_steps):
        if closed:
            tau, _ = law(qpos.copy(), qvel.copy())
            ctrl[:] = tau
        engine.step()
        if rec is not None:
            rec[k] = sensors[:, :READOUT_SIZE]
    return time.perf_counter() - start


def rollout_open_loop(plants: list[mujoco.MjModel], n_steps: int) -> float:
    """Seconds of ``mujoco.rollout`` over the plants, one thread, zero control."""
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.zeros((len(plants), mujoco.mj_stateSize(plants[0], spec)))
    data = mujoco.MjData(plants[0])
    data.qpos[:] = PAPER_Q0
    mujoco.mj_getState(plants[0], data, state[0], spec)
    state[:] = state[0]
    start = time.perf_counter()
    rollout.rollout(plants, [data], state, nstep=n_steps)
    return time.perf_counter() - start


def scalar_loop(plants: list[mujoco.MjModel], duration: float, runs: int = 5) -> float:
    """Seconds per arm of today's sequential ``simulate``, from ``runs`` runs."""
    ctrl = controllers(1)[0]
    start = time.perf_counter()
    for plant in plants[:runs]:
        simulate(plant, ctrl, INITIAL, duration=duration, target=PAPER_QD)
    return (time.perf_counter() - start) / runs


def worker(args: tuple[int, float, int, Any]) -> tuple[float, float]:
    """One process: build its plants, warm up, wait for the others, then run one batch.

    Returns:
        (wall start, end) [s] of the timed batch. The barrier lines the timed batches up, so
        that no worker's warm-up competes with another's timed run.
    """
    arms, duration, seed, barrier = args
    plants = perturbed_plants(arms, seed)
    closed_loop(plants, duration)  # builds the bank and first-touches the record
    barrier.wait()
    start = time.time()
    closed_loop(plants, duration)
    return start, time.time()


SWEEP_GOAL_S = 45.0  # the 10,000-sample Monte Carlo, on 2 cores [s]


def sweep_wall(samples: int) -> float:
    """Seconds of ``twolink sweep`` (one_step, payload and mass2 Monte Carlo) in a new process.

    The interpreter's start and imports count: what a user waits for, parquet written.
    """
    with tempfile.TemporaryDirectory() as tmp:
        argv = [
            "sweep",
            "--vary",
            "mass2=uniform(0.7,1.3)",
            "--vary",
            "payload=uniform(0,1)",
            "--samples",
            str(samples),
            "--controllers",
            "one_step",
            "--worst",
            "0",
            "--no-plots",
            "--out",
            os.path.join(tmp, "out"),
        ]
        code = f"from twolink_mj.cli.main import main; raise SystemExit(main({argv!r}))"
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, stderr=subprocess.DEVNULL)
        wall = time.perf_counter() - start
        if not os.path.isfile(os.path.join(tmp, "out", "results.parquet")):
            raise RuntimeError("the sweep wrote no results.parquet")
    return wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arms", type=int, default=1000, help="plants per batch")
    parser.add_argument("--duration", type=float, default=3.0, help="simulated time [s]")
    parser.add_argument("--workers", type=int, default=2, help="processes, one batch each")
    parser.add_argument("--repeats", type=int, default=3, help="best of this many")
    parser.add_argument(
        "--short", type=float, default=0.3, help="simulated time of the slow references [s]"
    )
    parser.add_argument(
        "--samples", type=int, default=10_000, help="samples of the timed sweep (0: skip it)"
    )
    parser.add_argument(
        "--controller",
        default="examples/sliding_mode.py:sliding_mode",
        help="a user's controller with control_batch, FILE.py:FACTORY or MODULE:FACTORY "
        "[default: the sliding-mode example]",
    )
    args = parser.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.2f} (1 min) on {os.cpu_count()} cores")
    plants = perturbed_plants(args.arms)
    bank_of(plants)
    dt = plants[0].opt.timestep
    n, short = round(args.duration / dt), round(args.short / dt)
    steps, short_steps = args.arms * n, args.arms * short
    closed, opened = [], []
    for _ in range(args.repeats):  # alternate, so that a slow spell hits both
        closed.append(closed_loop(plants, args.duration))
        opened.append(bank_open_loop(plants, n))
    rate = {
        "batch closed loop (N-arm model)": steps / min(closed),
        "open loop, same N-arm model": steps / min(opened),
        "mujoco.batch.Batch closed loop": short_steps / batch_engine(plants, short, closed=True),
        "mujoco.batch.Batch open loop": short_steps / batch_engine(plants, short, closed=False),
        "mujoco.rollout open loop": short_steps / rollout_open_loop(plants, short),
        "sequential scalar simulate": n / scalar_loop(plants, args.duration),
    }
    print(f"{args.arms} arms x {n} steps, RK4, dt = {dt * 1e3:g} ms (references: {short} steps)")
    head = rate["batch closed loop (N-arm model)"]
    for name, value in rate.items():
        print(f"  {name:34s} {value:12.4g} arm-steps/s  closed loop / this = {head / value:6.2f}")
    print(f"  (first closed-loop run of the process: {steps / closed[0]:.4g} arm-steps/s)")
    print(
        f"closed / open loop on the same model = {head / rate['open loop, same N-arm model']:.3f}"
        " (goal >= 0.8)"
    )
    mine, builtin = user_against_one_step(plants, args.controller, args.duration, args.repeats)
    print(
        f"  {args.controller} (control_batch): {steps / mine:.4g} arm-steps/s, built-in "
        f"one_step: {steps / builtin:.4g}; user / one_step = {builtin / mine:.3f} (goal >= 0.8)"
    )
    with multiprocessing.Manager() as manager, ProcessPoolExecutor(args.workers) as pool:
        barrier = manager.Barrier(args.workers)
        jobs = [(args.arms, args.duration, s, barrier) for s in range(args.workers)]
        spans = list(pool.map(worker, jobs))
    wall = max(e for _, e in spans) - min(s for s, _ in spans)
    total = args.workers * steps / wall
    print(f"{args.workers} workers x {args.arms} arms: {total:.4g} arm-steps/s (goal >= 1e6)")
    if args.samples:
        wall = sweep_wall(args.samples)
        goal = SWEEP_GOAL_S * args.samples / 10_000
        print(
            f"twolink sweep, {args.samples} samples of the 3 s maneuver, one_step: {wall:.1f} s "
            f"wall, {wall / goal:.2f} x the goal of {goal:g} s"
        )
    print(f"load average at end: {os.getloadavg()[0]:.2f} (1 min)")


if __name__ == "__main__":
    main()

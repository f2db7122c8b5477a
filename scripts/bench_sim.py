"""Time the closed loop (controller + physics + recording) against a bare mj_step loop.

Both run in the same process on the same model, interleaved, and the best of several repeats
is kept, so the printed ratio is robust to a noisy shared machine. The bare loop starts from
the run's own initial state: a moving arm costs about 7 % more per step than one resting
exactly at q = 0, whose arithmetic is all on zeros.

With ``--controller SPEC`` (``examples/sliding_mode.py:sliding_mode``) it also times that
controller named by its spec, as ``twolink simulate --controller`` runs it (the run's config
builds it through the spec), against the same factory's object passed to ``simulate()`` from
Python: naming a controller by file must cost nothing per step (goal <= 1.05).

    python scripts/bench_sim.py [--duration 3] [--repeats 11] [--controller SPEC]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import mujoco

from twolink_mj.control.factory import RunSettings
from twolink_mj.control.spec import resolve
from twolink_mj.runs.config import RunConfig
from twolink_mj.sim.closed_loop import Hold, simulate
from twolink_mj.sim.trajectory import InitialState


def bare_loop(model: mujoco.MjModel, config: RunConfig, n_steps: int) -> float:
    """The baseline: the same model from the same initial state, no controller, no recording."""
    start = time.perf_counter()
    data = mujoco.MjData(model)
    data.qpos[:] = config.q0
    step = mujoco.mj_step
    for _ in range(n_steps):
        step(model, data)
    return time.perf_counter() - start


def closed_loop(model: mujoco.MjModel, config: RunConfig, hold: Hold) -> float:
    """simulate(): controller, physics, per-step recording and the assembled Trajectory."""
    run = dataclasses.replace(config, hold=hold)
    start = time.perf_counter()
    run.simulate(model)
    return time.perf_counter() - start


def named_against_python(
    model: mujoco.MjModel, config: RunConfig, text: str, repeats: int
) -> tuple[float, float]:
    """Best seconds of (the controller by its spec through the config, the same from Python)."""
    spec = resolve(text)
    named = dataclasses.replace(config, controller_spec=spec)
    assert spec.factory is not None
    dt = float(model.opt.timestep)
    made = spec.factory(
        config.nominal(), config.q_target, None, RunSettings(period=dt, timestep=dt)
    )

    def by_spec() -> None:
        named.simulate(model)

    def by_object() -> None:
        simulate(
            model,
            made,
            InitialState(config.q0, config.qdot0),
            duration=config.duration,
            target=config.q_target,
        )

    best = {by_spec: float("inf"), by_object: float("inf")}
    for k in range(repeats):  # alternate which goes first: a slow spell hits both
        for run in (by_spec, by_object) if k % 2 == 0 else (by_object, by_spec):
            start = time.perf_counter()
            run()
            best[run] = min(best[run], time.perf_counter() - start)
    return best[by_spec], best[by_object]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3.0, help="simulated time [s]")
    parser.add_argument("--repeats", type=int, default=11, help="best of this many")
    parser.add_argument(
        "--controller", default=None, metavar="SPEC", help="also time this controller by spec"
    )
    args = parser.parse_args()
    config = RunConfig(duration=args.duration)
    model = config.load()
    n = round(args.duration / model.opt.timestep)
    best = {
        "bare mj_step": float("inf"),
        "closed loop, torque hold": float("inf"),
        "closed loop, synthetic hold": float("inf"),
    }
    for _ in range(args.repeats):
        best["bare mj_step"] = min(best["bare mj_step"], bare_loop(model, config, n))
        best["closed loop, torque hold"] = min(
            best["closed loop, torque hold"], closed_loop(model, config, "torque")
        )
        best["closed loop, synthetic hold"] = min(
            best["closed loop, synthetic hold"], closed_loop(model, config, "synthetic")
        )
    base = best["bare mj_step"]
    integrator = mujoco.mjtIntegrator(model.opt.integrator).name
    print(f"{n} steps, {integrator}, dt = {model.opt.timestep * 1e3:g} ms, best of {args.repeats}")
    for name, sec in best.items():
        print(
            f"  {name:30s} {sec * 1e3:8.2f} ms  {sec / n * 1e6:6.2f} us/step  "
            f"ratio {sec / base:5.2f}"
        )
    print(
        f"closed loop (torque hold) / bare mj_step = {best['closed loop, torque hold'] / base:.3f}"
        " (goal <= 1.3)"
    )
    if args.controller is not None:
        by_spec, by_object = named_against_python(model, config, args.controller, args.repeats)
        print(
            f"  {args.controller}: by spec {by_spec * 1e3:.2f} ms, the same object from Python "
            f"{by_object * 1e3:.2f} ms; spec / Python = {by_spec / by_object:.3f} (goal <= 1.05)"
        )


if __name__ == "__main__":
    main()

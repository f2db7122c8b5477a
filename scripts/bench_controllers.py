"""Time each controller per call on the paper's maneuver, against a bare mj_step in the same run.

Every controller of ``twolink compare`` runs the paper's maneuver under a tight limit (50 N m by
default, where the constraints are active for about an eighth of the calls) and without one;
each controller times its own ``control()`` calls. The constrained MPCs run once per QP solver
(OSQP, DAQP) and the NMPC once per NLP solver (IPOPT, FATROP), so that each pair is side by
side. Printed per case: the median and 99th percentile of the calls, the median of the calls
that needed a solver, and for the QP MPCs the median of the solver's own call
(``ConstrainedMPC._solve_qp``: with DAQP the previous active set's KKT check and, where that
fails, DAQP's update and solve; with OSQP its update and solve), each as µs and as a ratio to
one bare ``mj_step`` of the same model: the median of
3000 steps timed one by one, right before and after the case (their mean: the machine's load
drifts). The NMPCs' calls are also timed in the thread's CPU time, against a bare
``mj_step``'s CPU time (the mean of 20000): on a loaded machine a call of milliseconds waits for
a core, which its wall clock counts and a step of microseconds rarely sees; and each call's
fastest wall time across the repeats (``best_per_call``), for a loaded machine. Then the goals
of issue 21: constrained MPC median <= 2x mj_step with its solver call <= 1x; NMPC on FATROP
median <= 150x mj_step with its p99 within the control period (and <= 435x, the issue's 3 ms
where mj_step takes 6.9 µs). On a clean cache the first FATROP case builds its NLP's C library
first (5-8 s, before any timed call; a line on stderr says so).

    python scripts/bench_controllers.py [--limit 50] [--duration 3] [--repeats 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import time
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from twolink_mj.control.log import OK_STATUSES
from twolink_mj.control.mpc_qp import ConstrainedMPC
from twolink_mj.control.nmpc import NonlinearMPC
from twolink_mj.experiments.catalog.controllers import CONTROLLERS, CompareSettings
from twolink_mj.experiments.catalog.maneuvers import MANEUVERS
from twolink_mj.experiments.compare.runner import run_one
from twolink_mj.plant.mjcf import load_model
from twolink_mj.plant.torque_box import TorqueLimits, limit_label

QP_CONTROLLERS = ("mpc_n1", "mpc", "mpc_pred", "mpc_of")
SOLVE_S: list[float] = []  # the QP solver's own calls [s], from the wrappers below
NMPC_CPU_S: list[float] = []  # the NMPCs' control() calls, the thread's CPU time [s]


def _timed(
    fn: Callable[..., Any],
    *,
    into: list[float] = SOLVE_S,
    clock: Callable[[], float] = time.perf_counter,
) -> Callable[..., Any]:
    """``fn`` appending the ``clock`` time of each call [s] to ``into``."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        start = clock()
        out = fn(*args, **kwargs)
        into.append(clock() - start)
        return out

    return wrapper


def bare_step_cpu_us(model: mujoco.MjModel, n_steps: int = 20000) -> float:
    """One bare mj_step [µs] of the thread's CPU time: the mean over ``n_steps`` steps.

    On a shared machine the wall clock of a call of milliseconds includes the time the process
    waited for a core; CPU time leaves that out, for the NMPC and its baseline alike.
    """
    data = mujoco.MjData(model)
    start = time.thread_time()
    for _ in range(n_steps):
        mujoco.mj_step(model, data)
    return (time.thread_time() - start) / n_steps * 1e6


def nmpc_cpu(model: mujoco.MjModel, label: str) -> tuple[float, float, float]:
    """Print and return the NMPC calls' CPU time: (median, p99, bare mj_step) [µs]."""
    us = np.asarray(NMPC_CPU_S) * 1e6
    step = bare_step_cpu_us(model)
    med, p99 = float(np.median(us)), float(np.percentile(us, 99))
    print(
        f"{'':10} {label:>13} CPU time: mj_step {step:.2f} µs, median {med:.1f} µs "
        f"({med / step:.0f}x), p99 {p99:.1f} µs ({p99 / step:.0f}x)"
    )
    return med, p99, step


def best_per_call(times: list[np.ndarray], step: float, label: str) -> None:
    """Print the median and p99 over calls of each call's fastest time across the repeats.

    The repeats replay the same maneuver, so call k of every repeat solves nearly the same
    problem; its fastest time is the call's cost with the least of the machine's load in it
    (on a loaded machine the pooled p99 is the calls a core was taken from). A statistic for
    a loaded machine, next to the pooled one, not the goal's.

    Args:
        times: each repeat's per-call wall times [s], (n_calls,) each.
        step: a bare mj_step [µs], the ratios' baseline.
        label: the case, for the line.
    """
    if len(times) < 2 or len({t.size for t in times}) != 1:
        return
    us = np.min(np.vstack(times), axis=0) * 1e6
    med, p99 = float(np.median(us)), float(np.percentile(us, 99))
    print(
        f"{'':10} {label:>13} best of {len(times)} per call: median {med:.1f} µs "
        f"({med / step:.0f}x), p99 {p99:.1f} µs ({p99 / step:.0f}x)"
    )


def bare_step_us(model: mujoco.MjModel, n_steps: int = 3000) -> float:
    """One bare mj_step [µs]: the median of ``n_steps`` steps, each timed on its own.

    The same statistic as a controller's median per call, under the same load: on a shared
    machine the best of a few loops would set the baseline in its quietest moment.
    """
    data = mujoco.MjData(model)
    times = np.empty(n_steps)
    clock, step = time.perf_counter, mujoco.mj_step
    for k in range(n_steps):
        start = clock()
        step(model, data)
        times[k] = clock() - start
    return float(np.median(times)) * 1e6


def variants(name: str, base: CompareSettings) -> list[tuple[str, CompareSettings]]:
    """(solver label, settings) of each solver a controller is run with."""
    if name in QP_CONTROLLERS:
        return [(s, dataclasses.replace(base, qp_solver=s)) for s in ("osqp", "daqp")]
    if name == "nmpc":
        return [
            (s, dataclasses.replace(base, nmpc=dataclasses.replace(base.nmpc, solver=s)))
            for s in ("ipopt", "fatrop")
        ]
    if name == "nmpc_sqp":
        return [("sqp", base)]
    return [("—", base)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--limit", type=float, default=50.0, help="tight torque limit [N m]")
    parser.add_argument("--duration", type=float, default=3.0, help="simulated time [s]")
    parser.add_argument("--repeats", type=int, default=3, help="runs per case; all calls pooled")
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    args = parser.parse_args()
    ConstrainedMPC._solve_qp = _timed(ConstrainedMPC._solve_qp)  # type: ignore[method-assign]
    NonlinearMPC.control = _timed(  # type: ignore[method-assign]
        NonlinearMPC.control, into=NMPC_CPU_S, clock=time.thread_time
    )
    cpu: dict[tuple[str, str, str], tuple[float, float, float]] = {}  # NMPC CPU times [µs]
    base = load_model()
    settings = CompareSettings(duration=args.duration)
    print(
        f"mj_step: bare RK4 step, dt = {base.opt.timestep * 1e3:g} ms, median of single steps "
        "timed before and after each case"
    )
    head = (
        f"{'controller':10} {'solver':7} {'τmax':>5} {'mj_step µs':>10} {'median µs':>10} "
        f"{'p99 µs':>9} {'solver-call µs':>14} {'QP solve µs':>11} {'calls':>6} "
        f"{'median/step':>11} {'p99/step':>9} {'solver-call/step':>16} {'QP solve/step':>13}"
    )
    print(head)
    # (controller, solver, limit) -> (median, p99, solver-call median, QP solve median, step,
    # period), all in µs.
    results: dict[tuple[str, str, str], tuple[float, float, float, float, float, float]] = {}
    for name in args.controllers.split(","):
        for solver, case_settings in variants(name, settings):
            for limits in (TorqueLimits((args.limit, args.limit)), None):
                times, solver_times, solve = [], [], []
                period = 0.0
                step_before = bare_step_us(base)
                NMPC_CPU_S.clear()
                for _ in range(args.repeats):
                    SOLVE_S.clear()
                    run = run_one(base, MANEUVERS["paper"], limits, name, case_settings)
                    rec = run.record
                    times.append(rec.compute_s)
                    needed = np.array([s not in ("law", "inactive") for s in rec.status])
                    solver_times.append(rec.compute_s[needed])
                    solve.append(np.asarray(SOLVE_S))
                    period = run.trajectory.timestep * run.trajectory.control_every
                    assert all(s in OK_STATUSES for s in rec.status), rec.status_counts()
                step = 0.5 * (step_before + bare_step_us(base))
                us = np.concatenate(times) * 1e6
                solver_us = np.concatenate(solver_times) * 1e6
                solve_us = np.concatenate(solve) * 1e6
                med, p99 = float(np.median(us)), float(np.percentile(us, 99))
                s_med = float(np.median(solver_us)) if solver_us.size else float("nan")
                qp_med = float(np.median(solve_us)) if solve_us.size else float("nan")
                lim = limit_label(limits)
                results[(name, solver, lim)] = (med, p99, s_med, qp_med, step, period * 1e6)

                def show(x: float, width: int, digits: int = 1) -> str:
                    return f"{x:{width}.{digits}f}" if x == x else f"{'—':>{width}}"

                print(
                    f"{name:10} {solver:7} {lim:>5} {step:10.2f} {med:10.1f} {p99:9.1f} "
                    f"{show(s_med, 14)} {show(qp_med, 11)} {us.size:6d} {med / step:11.2f} "
                    f"{p99 / step:9.1f} {show(s_med / step, 16, 2)} {show(qp_med / step, 13, 2)}"
                )
                if NMPC_CPU_S:
                    cpu[(name, solver, lim)] = nmpc_cpu(base, f"{solver} {lim}")
                    best_per_call(times, step, f"{solver} {lim}")
    lim = limit_label(TorqueLimits((args.limit, args.limit)))
    print()
    for name, pair in [(n, ("osqp", "daqp")) for n in QP_CONTROLLERS] + [
        ("nmpc", ("ipopt", "fatrop"))
    ]:
        for limit in (lim, "none"):
            a, b = results.get((name, pair[0], limit)), results.get((name, pair[1], limit))
            if a is None or b is None:
                continue
            print(
                f"{name:8} τmax {limit:>4}: median {pair[0]} {a[0] / a[4]:8.2f}x "
                f"{pair[1]} {b[0] / b[4]:8.2f}x mj_step; p99 {pair[0]} {a[1] / a[4]:8.1f}x "
                f"{pair[1]} {b[1] / b[4]:8.1f}x; {pair[1]}/{pair[0]} median "
                f"{(b[0] / b[4]) / (a[0] / a[4]):.2f}"
            )
    print()
    for name in ("mpc", "mpc_pred", "mpc_of"):
        case = results.get((name, "daqp", lim))
        if case is None:
            continue
        med, _, s_med, qp_med, step, _ = case
        print(
            f"goal: constrained MPC ({name}, DAQP, τmax {lim}) median {med / step:.2f}x mj_step "
            f"<= 2: {'met' if med <= 2 * step else 'NOT met'}; QP solve {qp_med / step:.2f}x "
            f"<= 1: {'met' if qp_med <= step else 'NOT met'} (the whole call when a solve is "
            f"needed: {s_med / step:.2f}x)"
        )
    nmpc = results.get(("nmpc", "fatrop", lim))
    if nmpc is not None:
        med, p99, _, _, step, period = nmpc
        print(
            f"goal: NMPC on FATROP (τmax {lim}) median {med / step:.0f}x mj_step <= 150: "
            f"{'met' if med <= 150 * step else 'NOT met'}; p99 {p99 / 1e3:.2f} ms within its "
            f"{period / 1e3:g} ms period: {'met' if p99 <= period else 'NOT met'}"
        )
    for limit in (lim, "none"):
        ipopt, fatrop = cpu.get(("nmpc", "ipopt", limit)), cpu.get(("nmpc", "fatrop", limit))
        if ipopt is not None and fatrop is not None:
            (a_med, a_p99, a_step), (b_med, b_p99, b_step) = ipopt, fatrop
            print(
                f"NMPC CPU time, τmax {limit}: median ipopt {a_med / a_step:.0f}x fatrop "
                f"{b_med / b_step:.0f}x mj_step's CPU time (<= 150: "
                f"{'met' if b_med <= 150 * b_step else 'NOT met'}); p99 ipopt "
                f"{a_p99 / a_step:.0f}x fatrop {b_p99 / b_step:.0f}x (<= 435, 3 ms at 6.9 µs: "
                f"{'met' if b_p99 <= 435 * b_step else 'NOT met'})"
            )


if __name__ == "__main__":
    main()

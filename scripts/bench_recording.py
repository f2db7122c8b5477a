"""Time writing a run's .rrd against simulating the run, in the same process.

Each repeat simulates the paper's run, then writes its recording (the full default recording,
and for reference: plots only, an empty .rrd with and without the blueprint, and the
trajectory.npz). Repeats are interleaved and the median is kept; the first, cold recording of the
process (what one `twolink simulate` pays) is printed apart.

    python scripts/bench_recording.py [--duration 3] [--repeats 15]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import rerun as rr

from twolink_mj.runs.config import RunConfig
from twolink_mj.runs.folder import save_trajectory
from twolink_mj.sim.closed_loop import simulate
from twolink_mj.sim.trajectory import InitialState
from twolink_mj.viz.recording import APPLICATION_ID, RunContent, log_trajectory, write_recording


def timed(fn: Callable[[], object]) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def bare_rrd(path: Path, log: Callable[[rr.RecordingStream], None], blueprint=None) -> None:
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=path.name)
    rec.save(path, default_blueprint=blueprint)
    log(rec)
    rec.flush()
    rec.disconnect()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3.0, help="simulated time [s]")
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    config = RunConfig(duration=args.duration)
    model = config.load()
    controller = config.controller(model)
    start = InitialState(config.q0)
    out = Path(tempfile.mkdtemp(prefix="bench_recording_"))
    traj = simulate(model, controller, start, duration=config.duration, target=config.q_target)
    content = RunContent.of(traj, model=model, parameters=config.as_dict())

    def full() -> None:
        write_recording(out / "run.rrd", traj, model=model, parameters=config.as_dict())

    cold = timed(full)
    cases: dict[str, Callable[[], object]] = {
        "simulation": lambda: simulate(
            model, controller, start, duration=config.duration, target=config.q_target
        ),
        "recording (full default)": full,
        "  plots only": lambda: bare_rrd(out / "plots.rrd", lambda r: log_trajectory(r, traj)),
        "  empty .rrd + blueprint": lambda: bare_rrd(
            out / "bp.rrd", lambda r: None, content.blueprint()
        ),
        "  empty .rrd": lambda: bare_rrd(out / "empty.rrd", lambda r: None),
        "trajectory.npz (same data)": lambda: save_trajectory(out / "t.npz", traj),
    }
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(args.repeats):
        for name, fn in cases.items():
            times[name].append(timed(fn))
    median = {name: statistics.median(v) for name, v in times.items()}
    sim = median["simulation"]
    size = (out / "run.rrd").stat().st_size
    print(
        f"{traj.n} rows ({args.duration:g} s simulated), median of {args.repeats}; "
        f"run.rrd = {size / 1e6:.2f} MB"
    )
    for name, sec in median.items():
        print(f"  {name:28s} {sec * 1e3:8.2f} ms   / simulation {sec / sim:6.3f}")
    print(f"  {'first recording (cold)':28s} {cold * 1e3:8.2f} ms   / simulation {cold / sim:6.3f}")
    print(f"recording / simulation = {median['recording (full default)'] / sim:.3f} (goal <= 0.10)")
    marginal(config, model, controller, start, out, args.repeats, median)


def marginal(config, model, controller, start, out, repeats, short):
    """The per-step part of the cost: the same run 10x longer, differences of the medians.

    A recording has a fixed part (file, blueprint, the arm's geometry, flush) that does not
    grow with the run, and a part per row (the bulk columns); this separates the two.
    """
    long_duration = 10 * config.duration
    traj = simulate(model, controller, start, duration=long_duration, target=config.q_target)
    sims, recs = [], []
    for _ in range(max(3, repeats // 3)):
        sims.append(
            timed(
                lambda: simulate(
                    model, controller, start, duration=long_duration, target=config.q_target
                )
            )
        )
        recs.append(timed(lambda: write_recording(out / "long.rrd", traj, model=model)))
    d_sim = statistics.median(sims) - short["simulation"]
    d_rec = statistics.median(recs) - short["recording (full default)"]
    fixed = short["recording (full default)"] - d_rec / 9
    print(
        f"per-row part: {long_duration:g} s run adds {d_rec * 1e3:.1f} ms of recording to "
        f"{d_sim * 1e3:.1f} ms of simulation: marginal ratio {d_rec / d_sim:.3f}; "
        f"fixed part about {fixed * 1e3:.1f} ms per file"
    )


if __name__ == "__main__":
    main()

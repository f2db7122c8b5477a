"""``twolink simulate``: one closed-loop run of the paper's controller, written to a folder."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import mujoco

from twolink_mj.cli.options import (
    add_design,
    add_maneuver,
    add_plant,
    add_run_extras,
    run_config_from_args,
)
from twolink_mj.cli.render import add_video_arguments, render_from_args, video_options_from_args
from twolink_mj.cli.rerun_options import add_rerun_args, publish_live, recording_targets
from twolink_mj.errors import Interrupted, SimulationDiverged, TwolinkError
from twolink_mj.sim.metrics import RunMetrics
from twolink_mj.viz.recording import RunContent, write_recording
from twolink_mj.runs.config import RunConfig, metrics_of
from twolink_mj.runs.folder import (
    MANIFEST,
    METRICS,
    TRAJECTORY,
    manifest,
    output_lock,
    prepare_output_dir,
    save_trajectory,
    write_json,
)
from twolink_mj.sim.closed_loop import InitialState, Trajectory, simulate

COMMAND = "simulate"
ORDER = 10
HELP = "run the closed loop and write trajectory.npz, metrics.json, manifest.json and run.rrd"
DESCRIPTION = (
    "Simulate the feedback-linearized one-step MPC of Guechi et al. on the MuJoCo arm. "
    "Defaults are the paper's chosen design (w0 = 4 rad/s, zeta = sqrt(2)/2) and maneuver "
    "(theta0 = (pi/2, -pi/2) -> thetad = (-pi/2, pi/2) over 3 s). Angles in rad, time in s."
)
RECORDING = "run.rrd"
_PROGRESS_MIN_STEPS = 50_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The simulate command's options."""
    parser.add_argument(
        "--out", type=Path, default=Path("runs/simulate"),
        help="output folder [default: runs/simulate]",
    )
    add_plant(parser)
    add_maneuver(parser)
    add_design(parser)
    add_run_extras(parser)
    add_video_arguments(parser)
    add_rerun_args(parser)


def _progress(fraction: float) -> None:
    print(f"\r  simulating: {100 * fraction:5.1f} %", end="", file=sys.stderr, flush=True)


def save_outputs(
    out: Path, config: RunConfig, traj: Trajectory, metrics: RunMetrics, status: str,
    elapsed: float, *, model: mujoco.MjModel | None = None, recording: Path | None = None,
) -> list[Path]:
    """Write the run's files into ``out``, the manifest last; returns their paths.

    The recording goes to ``recording`` (default ``out/run.rrd``).
    """
    recording = out / RECORDING if recording is None else recording
    paths = [
        save_trajectory(out / TRAJECTORY, traj),
        write_json(out / METRICS, metrics.as_dict()),
        write_recording(
            recording, traj, model=model, parameters=config.as_dict(), metrics=metrics
        ),
    ]
    write_manifest(out, config, traj, status, elapsed, paths)
    return [*paths, out / MANIFEST]


def write_manifest(
    out: Path, config: RunConfig, traj: Trajectory, status: str, elapsed: float,
    files: list[Path],
) -> Path:
    """The run's manifest.json, listing ``files`` (relative to ``out`` where inside it)."""
    names = [str(p.relative_to(out)) if p.is_relative_to(out) else str(p) for p in files]
    info = manifest(
        config.as_dict(), status=status, rows=traj.n, wall_time_s=round(elapsed, 4), files=names
    )
    return write_json(out / MANIFEST, info)


def _render(out: Path, args: argparse.Namespace, *, diverged: bool) -> list[Path]:
    """The --video files; a diverged run that is too short to render only gets a warning."""
    try:
        return render_from_args(out, args)
    except TwolinkError as exc:
        if not diverged:
            raise
        print(f"twolink simulate: no video of the diverged run: {exc}", file=sys.stderr)
        return []


def print_summary(metrics: RunMetrics) -> None:
    """A short per-joint table on stdout."""
    print(f"{'':8}{'settle [s]':>11}{'overshoot [rad]':>17}{'[%]':>7}"
          f"{'tau min':>10}{'tau max':>10}{'final err':>11}")
    for i, j in enumerate(metrics.joints, start=1):
        print(f"joint {i}:{j.settling_time:11.3f} {j.overshoot:16.4g} {j.overshoot_pct:6.3g}"
              f" {j.tau_min:9.5g} {j.tau_max:9.5g} {j.final_error:10.2e}")
    print(f"(settling band ±{100 * metrics.joints[0].band:g} % of the "
          f"{metrics.joints[0].band_reference} size)")


def run(args: argparse.Namespace) -> int:
    """Validate everything, then simulate and write the outputs."""
    config = run_config_from_args(args)
    video_options_from_args(args)  # refuse bad video options or MUJOCO_GL before simulating
    model = config.load()
    controller = config.controller(model)
    out = prepare_output_dir(args.out)
    targets = recording_targets(args, out / RECORDING)
    n_steps = round(config.duration / model.opt.timestep)
    progress = _progress if n_steps >= _PROGRESS_MIN_STEPS else None
    with output_lock(out):
        start = time.perf_counter()
        status = "complete"
        failure: Exception | None = None
        try:
            traj = simulate(
                model, controller, InitialState(config.q0, config.qdot0),
                duration=config.duration, control_every=config.control_every, hold=config.hold,
                q_noise_std=config.q_noise_std, seed=config.seed, progress=progress,
            )
        except (SimulationDiverged, Interrupted) as exc:
            traj, failure = exc.trajectory, exc
            status = "diverged" if isinstance(exc, SimulationDiverged) else "interrupted"
        if progress is not None:
            print(file=sys.stderr)
        elapsed = time.perf_counter() - start
        metrics = metrics_of(config, traj)
        paths = save_outputs(
            out, config, traj, metrics, status, elapsed, model=model, recording=targets.path
        )
        print(f"simulated {traj.t[-1]:.3f} s ({traj.n} rows) in {elapsed:.3f} s: {status}")
        print_summary(metrics)
        print("wrote " + ", ".join(str(p) for p in paths))
        if not isinstance(failure, Interrupted):
            videos = _render(out, args, diverged=failure is not None)
            if videos:
                write_manifest(out, config, traj, status, elapsed, [*paths[:-1], *videos])
    if not isinstance(failure, Interrupted):
        # Last, since --serve keeps serving until Ctrl-C.
        publish_live(
            targets,
            RunContent.of(traj, model=model, parameters=config.as_dict(), metrics=metrics),
        )
    if failure is not None:
        raise failure
    return 0

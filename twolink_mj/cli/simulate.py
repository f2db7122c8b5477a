"""``twolink simulate``: one closed-loop run of the paper's controller, written to a folder."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from twolink_mj.cli.config_file import add_config_arguments, replay_options
from twolink_mj.cli.controller_options import add_controller, simulate_spec
from twolink_mj.cli.options import (
    add_design,
    add_disturbances,
    add_maneuver,
    add_plant,
    add_run_extras,
    number,
    numbers,
)
from twolink_mj.cli.output_options import add_output, output_dir
from twolink_mj.cli.reference_options import add_reference, run_config_with_reference
from twolink_mj.cli.render import add_video_arguments, render_from_args, video_options_from_args
from twolink_mj.cli.rerun_options import add_rerun_args, live_run, recording_targets
from twolink_mj.errors import (
    ConfigError,
    Interrupted,
    SimulationDiverged,
    TwolinkError,
    WriteFailed,
)

if TYPE_CHECKING:
    import mujoco

    from twolink_mj.control.spec import ControllerSpec
    from twolink_mj.plant.torque_box import TorqueLimits
    from twolink_mj.runs.config import RunConfig
    from twolink_mj.sim.metrics import RunMetrics
    from twolink_mj.viz.scene_log import ArmScene

COMMAND = "simulate"
ORDER = 10
# Tables of a --config file that are not options: [controllers.LABEL] spec = "..", params.
CONFIG_TABLES = ("controllers",)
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
    add_output(parser, Path("runs/simulate"), replay=True)
    add_plant(parser)
    add_maneuver(parser)
    g = parser.add_argument_group("controller (default: the paper's, of the design options below)")
    add_controller(g)
    g.add_argument(
        "--limits",
        type=torque_box,
        default=None,
        metavar="TAU[,TAU2]",
        help="torque box of the plant's motors [N m], one value or two (per joint), or none; "
        "also given to --controller's factory [default: none]",
    )
    add_design(parser)
    add_run_extras(parser)
    add_disturbances(parser)
    add_reference(parser)
    add_video_arguments(parser)
    g = parser.add_argument_group("live viewer (MuJoCo's own; needs a display)")
    g.add_argument(
        "--viewer",
        action="store_true",
        help="show the run in MuJoCo's viewer as it runs, paced to real time, then write it "
        "as usual (replay it later with twolink view)",
    )
    g.add_argument(
        "--realtime",
        type=number,
        default=None,
        metavar="FACTOR",
        help="with --viewer: simulated seconds per wall-clock second, > 0 [default: 1]",
    )
    add_rerun_args(parser)
    add_config_arguments(parser, replay=True)


def load_json(path: Path) -> dict[str, Any]:
    """A manifest as a dict (``--replay`` has read it already: errors are its)."""
    try:
        info = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"--replay: {str(path)!r} is not readable JSON ({exc})") from None
    return info if isinstance(info, dict) else {}


def _progress(fraction: float) -> None:
    print(f"\r  simulating: {100 * fraction:5.1f} %", end="", file=sys.stderr, flush=True)


def _render(out: Path, args: argparse.Namespace, *, diverged: bool) -> list[Path]:
    """The --video files; a diverged run that is too short to render only gets a warning."""
    try:
        return render_from_args(out, args)
    except TwolinkError as exc:
        if not diverged:
            raise
        print(f"twolink simulate: no video of the diverged run: {exc}", file=sys.stderr)
        return []


def _wants_video(args: argparse.Namespace) -> bool:
    return bool(getattr(args, "video", False))


def print_summary(metrics: RunMetrics) -> None:
    """A short per-joint table on stdout; the offset sits beside the settling time.

    A band wider than the steady-state error still counts as settled, so the table shows
    both; "—" marks a joint that never settles. For a moving reference every error is
    θd(t) − θ(t) and settling and overshoot are "n/a" (defined for a step only). The drift is
    the mean rate of θ − θd over the last 10 % (the creep of a soft friction, say).
    """
    print(
        f"{'':8}{'settle [s]':>11}{'offset [rad]':>14}{'overshoot [rad]':>17}{'[%]':>7}"
        f"{'tau min':>10}{'tau max':>10}{'final err':>11}{'drift [rad/s]':>15}"
    )
    for i, j in enumerate(metrics.joints, start=1):
        if metrics.moving:
            settle, over, pct = f"{'n/a':>11}", f"{'n/a':>16}", f"{'n/a':>6}"
        else:
            settle = f"{j.settling_time:11.3f}" if j.settled else f"{'—':>11}"
            over, pct = f"{j.overshoot:16.4g}", f"{j.overshoot_pct:6.3g}"
        print(
            f"joint {i}:{settle} {j.offset:13.2e} {over} {pct}"
            f" {j.tau_min:9.5g} {j.tau_max:9.5g} {j.final_error:10.2e} {j.drift_rate:14.2e}"
        )
    if metrics.moving:
        print("(errors against θd(t); settling and overshoot: n/a, the reference moves)")
    else:
        print(
            f"(settling band ±{100 * metrics.joints[0].band:g} % of the "
            f"{metrics.joints[0].band_reference} size)"
        )
    tr = metrics.tracking
    if tr is not None:
        print(
            f"tracking from t = {tr.transient:g} s: RMS error {tr.rms[0]:.3e} / {tr.rms[1]:.3e} "
            f"rad, max {tr.max[0]:.3e} / {tr.max[1]:.3e} rad; tip RMS {tr.tip_rms:.3e} m, max "
            f"{tr.tip_max:.3e} m; peak torque {tr.peak_tau[0]:.4g} / {tr.peak_tau[1]:.4g} N·m"
        )


def _live_view(args: argparse.Namespace, config: RunConfig, model: mujoco.MjModel) -> Any:
    """The --viewer window (a ``LiveView``), or None; refuses a bad --realtime."""
    if not args.viewer:
        return None
    import numpy as np

    from twolink_mj.sim.closed_loop import reference_tip
    from twolink_mj.validate import positive
    from twolink_mj.viz.viewer import LiveView

    realtime = positive("--realtime", 1.0 if args.realtime is None else args.realtime)
    reference = config.reference
    if reference is None:
        q_target = tuple(config.q_target)
        return LiveView(model, realtime=realtime, target_at=lambda _t: q_target)
    times = np.linspace(0.0, config.duration, 2001)
    return LiveView(
        model,
        realtime=realtime,
        target_at=lambda t: reference.sample([t])[0][0],
        reference=reference_tip(model, reference, times)[1],
    )


def run(args: argparse.Namespace) -> int:
    """Validate everything, then simulate and write the outputs (see ``runs/staging.py``)."""
    with contextlib.ExitStack() as cleanup:  # ends the live stream and --serve's server
        return _simulate(args, cleanup)


def torque_box(text: str) -> str:
    """``--limits``: ``none``, one limit for both joints, or two [N m]; checked, kept as text."""
    try:
        limits_of(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text.strip()


def limits_of(text: str | None) -> TorqueLimits | None:
    """The torque box of ``--limits`` text (None or ``none``: no box)."""
    from twolink_mj.plant.torque_box import TorqueLimits  # MuJoCo: not for --help

    if text is None or text.strip().lower() == "none":
        return None
    values = numbers(text)
    return TorqueLimits((values[0], values[-1]))


def _controller_spec(args: argparse.Namespace) -> ControllerSpec | None:
    """The run's controller spec: --controller's, or on --replay the one the run recorded.

    A replay finds the recorded factory again and refuses a source file that changed.
    """
    from twolink_mj.control.spec import from_dict, split_label

    replay = getattr(args, "replay", None)
    if replay is not None:
        path = replay / "manifest.json" if replay.is_dir() else replay
        record = (load_json(path).get("parameters") or {}).get("controller")
        named = None if args.controller is None else split_label(args.controller)[0]
        if record is not None and named == record.get("label"):
            from twolink_mj.experiments.catalog.controllers import BUILTIN_FACTORIES

            return from_dict(record, builtins=BUILTIN_FACTORIES)
    return simulate_spec(args.controller, args.config)


def _simulate(args: argparse.Namespace, cleanup: contextlib.ExitStack) -> int:
    # Imported here, not at the top: `twolink simulate --help` needs none of them. rerun
    # (viz.recording, viz.scene_log) comes in only where the recording is made, so that a
    # refused run never pays for it.
    from twolink_mj.viz.gl_backend import import_mujoco_without_gl

    if not args.viewer:  # --viewer keeps mujoco's own GL binding, as MuJoCo's viewer is used
        import_mujoco_without_gl()  # --video renders through gl_backend.open_context
    from twolink_mj.control.spec import probe
    from twolink_mj.plant.params import unmodeled
    from twolink_mj.runs.config import ideal_loop, result_of
    from twolink_mj.runs.folder import run_folder, write_run
    from twolink_mj.sim.trajectory import check_rows

    config = run_config_with_reference(args)
    spec = _controller_spec(args)
    config = dataclasses.replace(config, limits=limits_of(args.limits), controller_spec=spec)
    if args.realtime is not None and not args.viewer:
        raise ConfigError(f"--realtime {args.realtime:g} paces the --viewer; give --viewer too")
    if args.viewer:
        from twolink_mj.viz.viewer import check_display

        check_display()  # first: mujoco.viewer would end the process without a display
    video_options = video_options_from_args(args)  # refuse bad options or MUJOCO_GL first
    model = config.load()
    check_rows(config.duration / model.opt.timestep + 1)
    ctrl = config.controller(model)  # refuse a bad design or spec before anything is written
    if spec is not None:
        probe(spec.named, ctrl, 0.0, config.q0, config.qdot0)
        if config.hold == "synthetic" and not hasattr(ctrl, "linearizing_torque"):
            raise ConfigError(
                f"--hold synthetic needs the controller's linearizing_torque; "
                f"{spec.named!r} has none"
            )
    if video_options is not None:
        from twolink_mj.viz.video import check_before_run  # numpy, MuJoCo's renderer

        check_before_run(video_options, model, duration=config.duration)
    left_out = unmodeled(model)
    if left_out:
        terms = ", ".join(f"{k} {v}" for k, v in left_out.items())
        print(
            f"twolink simulate: note: the controller's point-mass model leaves out {terms} "
            "of this plant (stated in manifest.json under plant.unmodeled)",
            file=sys.stderr,
        )
    out = output_dir(args)
    if args.replay is not None and args.out is None:
        print(f"twolink simulate: the replay goes into a new folder, {out}", file=sys.stderr)
    targets = recording_targets(args, out / RECORDING)  # before the folder is made
    live = _live_view(args, config, model)
    n_steps = round(config.duration / model.opt.timestep)

    # --connect and --serve stream the run as it runs; the .rrd is written as without them.
    def scene() -> ArmScene:
        from twolink_mj.viz.scene_log import ArmScene

        return ArmScene.from_model(model)

    streaming = live_run(
        targets,
        scene,
        lambda: ideal_loop(config, dt=model.opt.timestep, n=n_steps + 1)[0],
    )
    if streaming is not None:
        cleanup.callback(streaming.close)
    chunk = None if streaming is None else streaming.chunk
    progress = _progress if n_steps >= _PROGRESS_MIN_STEPS else None
    with run_folder(out, COMMAND, overwrite=args.overwrite) as folder:
        start = time.perf_counter()
        status = "complete"
        failure: Exception | None = None
        try:
            if live is None:
                traj = config.simulate(model, progress=progress, chunk=chunk)
            else:
                with live:
                    traj = config.simulate(
                        model,
                        progress=progress,
                        watch=live.watch,
                        watch_every=live.every,
                        chunk=chunk,
                    )
        except (SimulationDiverged, Interrupted) as exc:
            traj, failure = exc.trajectory, exc
            status = "diverged" if isinstance(exc, SimulationDiverged) else "interrupted"
        if progress is not None:
            print(file=sys.stderr)
        elapsed = time.perf_counter() - start
        result = result_of(config, model, traj)
        metrics = result.metrics
        with folder.staged(parameters=config.as_dict()) as stage:
            rrd = stage.dir / RECORDING if args.save is None else targets.path

            def recording(_out: Path) -> Path:
                from twolink_mj.viz.recording import write_recording

                if args.save is not None:  # checked writable; made only now, with the run
                    try:
                        rrd.parent.mkdir(parents=True, exist_ok=True)
                    except OSError as exc:
                        raise WriteFailed(f"{exc.strerror or exc} (creating {rrd.parent})") from exc
                return write_recording(
                    rrd,
                    traj,
                    model=model,
                    parameters=config.as_dict(),
                    metrics=metrics,
                    ideal=result.q_linear,
                )

            def video(_out: Path) -> list[Path]:
                return _render(stage.dir, args, diverged=failure is not None)

            def write(extras: list[Callable[[Path], Path | list[Path]]]) -> list[Path]:
                return write_run(
                    stage.dir,
                    result,
                    status=status,
                    elapsed=elapsed,
                    extras=extras,
                    options=replay_options(args),
                )

            staged = write([recording])
            if not isinstance(failure, Interrupted) and _wants_video(args):
                # The video renders from the staged folder, whose manifest then lists it too.
                staged = write([lambda _out: staged[2], video])
            paths = stage.commit()
        if args.save is not None:
            paths.insert(2, targets.path)
        simulated = traj.t[-1] if traj.n else 0.0
        print(f"simulated {simulated:.3f} s ({traj.n} rows) in {elapsed:.3f} s: {status}")
        print_summary(metrics)
        print("wrote " + ", ".join(str(p) for p in paths))
    if streaming is not None and not isinstance(failure, Interrupted):
        from twolink_mj.viz.recording import RunContent

        # Last, since --serve keeps serving until Ctrl-C.
        streaming.finish(
            RunContent.of(
                traj,
                model=model,
                parameters=config.as_dict(),
                metrics=metrics,
                ideal=result.q_linear,
            ),
        )
        streaming.serve()
    if failure is not None:
        raise failure
    return 0

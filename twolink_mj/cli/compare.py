"""``twolink compare``: every controller on several maneuvers under several torque limits."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from twolink_mj.cli.config_file import add_config_arguments, load_toml
from twolink_mj.cli.controller_options import SPEC_HELP, entries, spec_list
from twolink_mj.cli.converters import names, number, whole
from twolink_mj.cli.options import add_metrics, add_plant, plant_edits, plant_options
from twolink_mj.cli.output_options import add_output
from twolink_mj.cli.progress import Progress
from twolink_mj.control.choices import NMPC_DEFAULTS, NMPC_SOLVERS, QP_SOLVERS
from twolink_mj.errors import ConfigError, Interrupted
from twolink_mj.experiments.catalog.choices import parse_limits, select
from twolink_mj.experiments.catalog.menu import (
    CONTROLLER_TRACKS,
    DEFAULT_DURATION,
    DEFAULT_LIMITS,
    DEFAULT_MPC_TUNING,
    MANEUVERS_FILE,
    TRACKING_TASKS_FILE,
    descriptions,
)
from twolink_mj.plant.perturbation import PlantPerturbation

# The parser is built from the light modules above (the catalogue's menu, the choices); the
# controllers, the simulation and the writers (numpy, MuJoCo, CasADi, OSQP, matplotlib,
# rerun) are imported where the command runs, so that `twolink compare --help` needs none.
if TYPE_CHECKING:
    from twolink_mj.experiments.catalog.controllers import CompareSettings, ControllerEntry
    from twolink_mj.experiments.compare.runner import CompareRun

COMMAND = "compare"
# Tables of a --config file that are not options: [maneuvers.NAME] q0 = [..], q_target = [..].
# [controllers.LABEL] spec = "..", and the factory's keyword parameters.
CONFIG_TABLES = ("maneuvers", "controllers")
ORDER = 40
HELP = (
    "compare MPC, LQ, computed-torque PD and nonlinear MPC under torque limits (table, plots, .rrd)"
)
_N_TRACKING = sum(CONTROLLER_TRACKS.values())
DESCRIPTION = (
    "Run every controller on each maneuver under each torque limit (plant limits through the "
    "MJCF actuators), then write table.md, table.csv, four PNG figures and compare.rrd. "
    f"Defaults: all {len(CONTROLLER_TRACKS)} controllers x 4 maneuvers x limits 50,100,200,none "
    f"N m, 4 s each ({len(CONTROLLER_TRACKS) * 16} runs), and the {_N_TRACKING} controllers with "
    f"a tracking version x 3 tracking tasks x the same limits ({_N_TRACKING * 12} runs); about "
    "4.5 minutes on a 2-core AMD EPYC. --quick: the paper's maneuver, limits 50 and none, 2 s "
    "(a few seconds)."
)
TABLE_MD = "table.md"
TABLE_CSV = "table.csv"
RECORDING = "compare.rrd"
QUICK_LIMITS = ("50", "none")
QUICK_DURATION = 2.0
_DEFAULT_LIMITS_TEXT = ",".join("none" if x is None else f"{x:g}" for x in DEFAULT_LIMITS)


def write_text(path: Path, text: str) -> Path:
    """Write a text file atomically."""
    from twolink_mj.runs.staging import atomic_write

    def write(tmp: Path) -> None:
        tmp.write_text(text, encoding="utf-8")

    return atomic_write(path, write)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The compare command's options."""
    add_config_arguments(parser)
    add_output(parser, Path("runs/compare"))
    parser.add_argument(
        "--controllers",
        type=spec_list,
        default=None,
        help=f"comma-separated: built-ins from {','.join(CONTROLLER_TRACKS)}, or specs "
        f"({SPEC_HELP}), or labels of a --config file's [controllers.LABEL] tables [default: "
        "the config file's, else all built-ins]",
    )
    parser.add_argument(
        "--plant",
        type=plant_edits,
        default="",
        metavar="KEY=VALUE,...",
        help="change the plant of every run, not the controllers' model, e.g. "
        "mass2=1.5,payload=0.5 (keys: twolink simulate --help) [default: none]",
    )
    parser.add_argument(
        "--maneuvers",
        type=names,
        default=None,
        help="comma-separated, from "
        + "; ".join(f"{n}: {d}" for n, d in descriptions(MANEUVERS_FILE).items())
        + "; tracking tasks (each controller's tracking version; the offset-free ones skip "
        "them): "
        + "; ".join(f"{n}: {d}" for n, d in descriptions(TRACKING_TASKS_FILE).items())
        + " [default: all; --quick: paper]",
    )
    parser.add_argument(
        "--limits",
        type=names,
        default=None,
        help="torque limits [N m] for both joints, comma-separated, 'none' for no limit "
        f"[default: {_DEFAULT_LIMITS_TEXT}; --quick: {','.join(QUICK_LIMITS)}]",
    )
    parser.add_argument(
        "--duration",
        type=number,
        default=None,
        help=f"simulated time per run [s] [default: {DEFAULT_DURATION:g}; "
        f"--quick: {QUICK_DURATION:g}]",
    )
    parser.add_argument(
        "--quick", action="store_true", help="a small comparison for smoke tests (see above)"
    )
    parser.add_argument("--no-recording", action="store_true", help="skip compare.rrd")
    parser.add_argument(
        "--quiet", action="store_true", help="no progress on stderr (the table is still printed)"
    )
    g = parser.add_argument_group("multi-step MPC (mpc, mpc_pred)")
    g.add_argument(
        "--mpc-horizon",
        type=whole,
        default=DEFAULT_MPC_TUNING.horizon,
        help=f"prediction horizon N [steps] [default: {DEFAULT_MPC_TUNING.horizon}]",
    )
    g.add_argument(
        "--mpc-control-horizon",
        type=whole,
        default=DEFAULT_MPC_TUNING.control_horizon,
        help=f"control horizon Nu <= N [steps] [default: {DEFAULT_MPC_TUNING.control_horizon}]",
    )
    g.add_argument(
        "--mpc-step",
        type=number,
        default=DEFAULT_MPC_TUNING.step,
        help=f"prediction step [s] [default: {DEFAULT_MPC_TUNING.step:g}]",
    )
    g.add_argument(
        "--mpc-r",
        type=number,
        default=DEFAULT_MPC_TUNING.r,
        help=f"weight of v^2 [s^4/rad^2] [default: {DEFAULT_MPC_TUNING.r:g}]",
    )
    g.add_argument(
        "--qp-solver",
        choices=QP_SOLVERS,
        default="daqp",
        help="QP solver of mpc_n1, mpc, mpc_pred and mpc_of: daqp (dense active set, exact on "
        "its active set) or osqp (ADMM, polished) [default: daqp]",
    )
    nm = NMPC_DEFAULTS
    g = parser.add_argument_group("nonlinear MPC (nmpc, nmpc_sqp)")
    g.add_argument(
        "--nmpc-period",
        type=number,
        default=nm.period,
        help=f"control period [s], a multiple of the timestep [default: {nm.period:g}]",
    )
    g.add_argument(
        "--nmpc-horizon",
        type=whole,
        default=nm.horizon,
        help=f"shooting intervals N [default: {nm.horizon}]",
    )
    g.add_argument(
        "--nmpc-step",
        type=number,
        default=nm.step,
        help=f"interval length [s] [default: {nm.step:g}]",
    )
    g.add_argument(
        "--nmpc-solver",
        choices=[x for x in NMPC_SOLVERS if x != "sqp"],
        default=nm.solver,
        help=f"NLP solver of nmpc (nmpc_sqp is always the SQP) [default: {nm.solver}]",
    )
    add_metrics(parser)
    add_plant(parser)


def settings_from_args(args: argparse.Namespace) -> CompareSettings:
    """The comparison's tuning from the arguments (validated by the spec classes)."""
    from twolink_mj.control.nmpc import NMPCSpec
    from twolink_mj.experiments.catalog.controllers import DEFAULT_MPC, CompareSettings

    duration = (
        args.duration
        if args.duration is not None
        else (QUICK_DURATION if args.quick else DEFAULT_DURATION)
    )
    mpc = dataclasses.replace(
        DEFAULT_MPC,
        horizon=args.mpc_horizon,
        control_horizon=args.mpc_control_horizon,
        step=args.mpc_step,
        r=args.mpc_r,
    )
    nmpc = NMPCSpec(
        period=args.nmpc_period,
        horizon=args.nmpc_horizon,
        step=args.nmpc_step,
        solver=args.nmpc_solver,
    )
    return CompareSettings(
        mpc=mpc,
        nmpc=nmpc,
        qp_solver=args.qp_solver,
        duration=duration,
        band=args.band,
        band_reference=args.band_reference,
    )


def _specs(chosen: list[ControllerEntry], plant: PlantPerturbation) -> dict[str, object]:
    """The manifest's record of the users' controllers and of the changed plant, if any."""
    out: dict[str, object] = {}
    users = [e.as_dict() for e in chosen if e.spec is not None]
    if users:
        out["controller_specs"] = users
    if plant.values:
        out["plant"] = plant.as_dict()
    return out


def _note(run: CompareRun) -> str:
    """One finished run in a line: settling, offset, peak torque, compute time."""
    s = run.summary()
    settle = (
        "  (tracking)"
        if s.moving
        else f"{s.settle:6.3f} s"
        if s.settle == s.settle
        else "  not settled"
    )
    offset = max(abs(x) for x in s.offset)
    return (
        f"{run.name:<36} settle {settle}  offset {offset:8.2e} rad  "
        f"peak {max(s.peak_tau):7.1f} N·m  "
        f"median {s.compute_median_us:8.1f} µs  ({run.wall_s:.2f} s)"
    )


def run(args: argparse.Namespace) -> int:
    """Validate everything, run the comparison, write the outputs."""
    from twolink_mj.control.reference import start_state
    from twolink_mj.experiments.catalog.controllers import CONTROLLERS
    from twolink_mj.experiments.catalog.maneuvers import MANEUVERS, TRACKING_TASKS, maneuvers_from
    from twolink_mj.experiments.compare.runner import run_comparison
    from twolink_mj.experiments.compare.table import table_csv, table_markdown
    from twolink_mj.plant.torque_box import limit_label
    from twolink_mj.runs.folder import run_folder
    from twolink_mj.runs.staging import MANIFEST, manifest, write_json
    from twolink_mj.sim.trajectory import check_rows

    settings = settings_from_args(args)
    catalog = {**MANEUVERS, **TRACKING_TASKS}
    if args.config is not None:
        tables = load_toml(args.config).get("maneuvers", {})
        catalog.update(maneuvers_from(tables, source=f"config file {str(args.config)!r}"))
    maneuvers = (
        args.maneuvers
        if args.maneuvers is not None
        else (["paper"] if args.quick else list(catalog))
    )
    limit_args = (
        args.limits
        if args.limits is not None
        else (
            list(QUICK_LIMITS)
            if args.quick
            else ["none" if x is None else str(x) for x in DEFAULT_LIMITS]
        )
    )
    limits = parse_limits(limit_args)
    maneuvers = list(select(maneuvers, catalog, "maneuver"))
    chosen = entries(args.controllers, args.config, list(CONTROLLERS))
    controllers = [e.name for e in chosen]
    plant = PlantPerturbation.parse(args.plant)
    options = plant_options(args)
    base = options.build()
    dt = float(base.opt.timestep)
    nominal = options.nominal()
    points = [catalog[m] for m in maneuvers if not catalog[m].tracking]
    tasks = [catalog[m] for m in maneuvers if catalog[m].tracking]
    for i, entry in enumerate(chosen):
        entry.control_every(settings, dt)  # refuse a bad period before any run
        if entry.spec is None or entry.spec.kind == "builtin":
            continue
        # A user's controller makes its first call now, on a set point and on a tracking task;
        # one whose factory refuses a moving reference skips the tracking tasks.
        if points:
            entry.probe(
                nominal, points[0].q_target, limits[0], settings,
                timestep=dt, control_every=1, q0=points[0].q0,
            )  # fmt: skip
        if tasks:
            reference = tasks[0].reference_for(nominal)
            try:
                entry.build(nominal, reference, limits[0], settings, timestep=dt, control_every=1)
            except ConfigError as exc:
                chosen[i] = dataclasses.replace(entry, tracks=False)
                print(f"twolink compare: note: skipping the tracking tasks: {exc}", file=sys.stderr)
                continue
            q0, qdot0 = start_state(reference)
            entry.probe(
                nominal, reference, limits[0], settings,
                timestep=dt, control_every=1, q0=q0, qdot0=qdot0,
            )  # fmt: skip
    check_rows(settings.duration / base.opt.timestep + 1, what="each run")
    with run_folder(args.out, COMMAND, overwrite=args.overwrite) as folder:
        start = time.perf_counter()
        status = "complete"
        failure: Exception | None = None
        shown = Progress("compare", "runs", quiet=args.quiet)
        try:
            runs = run_comparison(
                options,
                maneuvers=maneuvers,
                limits=limits,
                controllers=chosen,
                settings=settings,
                progress=lambda k, total, run: shown(k, total, _note(run)),
                catalog=catalog,
                plant=plant,
            )
        except Interrupted as exc:
            runs, failure, status = list(exc.trajectory), exc, "interrupted"
        finally:
            shown.close()
        elapsed = time.perf_counter() - start
        # The writers bring in matplotlib and rerun: only now, not for --help.
        from twolink_mj.experiments.compare.overlays import write_overlays
        from twolink_mj.experiments.compare.plots import write_figures
        from twolink_mj.experiments.compare.recording import write_compare_recording

        if not runs:
            raise ConfigError("no run finished; nothing written") if failure is None else failure
        summaries = [r.summary() for r in runs]
        md = table_markdown(summaries)
        with folder.staged(parameters=settings.as_dict()) as stage:
            staged = [
                write_text(stage.dir / TABLE_MD, md),
                write_text(stage.dir / TABLE_CSV, table_csv(summaries)),
                *write_figures(stage.dir, summaries),
                *write_overlays(stage.dir, runs),
            ]
            if not args.no_recording:
                staged.append(write_compare_recording(stage.dir / RECORDING, runs))
            info = manifest(
                settings.as_dict(),
                kind=COMMAND,
                status=status,
                runs=len(runs),
                wall_time_s=round(elapsed, 3),
                maneuvers={
                    m: catalog[m].description for m in dict.fromkeys(r.maneuver.name for r in runs)
                },
                limits=[limit_label(lim) for lim in limits],
                controllers=controllers,
                **_specs(chosen, plant),
                files=[p.name for p in staged],
            )
            write_json(stage.dir / MANIFEST, info)
            files = stage.commit()
    print(md)
    diverged = sum(1 for r in runs if r.status != "complete")
    print(
        f"{len(runs)} runs in {elapsed:.1f} s ({diverged} diverged); wrote "
        + ", ".join(str(p) for p in files)
    )
    if failure is not None:
        raise failure
    return 0

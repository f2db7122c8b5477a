"""``twolink sweep``: grids and Monte Carlo over plant errors, disturbances, designs and limits."""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from twolink_mj.cli.compare import write_text
from twolink_mj.cli.config_file import add_config_arguments
from twolink_mj.cli.controller_options import SPEC_HELP, entries, spec_list
from twolink_mj.cli.converters import count, names, number, whole
from twolink_mj.cli.options import (
    KeepLinesFormatter,
    add_control_every,
    add_disturbances,
    add_plant,
    add_run_extras,
    disturbances_from_args,
    plant_options,
)
from twolink_mj.cli.output_options import add_output
from twolink_mj.cli.progress import Progress, add_quiet
from twolink_mj.errors import ConfigError, Interrupted
from twolink_mj.experiments.catalog.choices import parse_limits
from twolink_mj.experiments.catalog.menu import CONTROLLER_TRACKS, MANEUVERS_FILE, descriptions
from twolink_mj.experiments.sweep.choices import BATCH_SAMPLES, EXECUTORS, SCALAR_SAMPLES
from twolink_mj.experiments.sweep.space import keys_help, parse_axis

# The parser is built from the light modules above; the sweep's runner, store and tasks
# (numpy, MuJoCo, pyarrow, the controllers) are imported where the command runs, so that
# `twolink sweep --help` needs none of them.
if TYPE_CHECKING:
    from twolink_mj.experiments.sweep.runner import SweepOutcome, SweepSpec

COMMAND = "sweep"
ORDER = 45
HELP = "robustness sweep: grid or Monte Carlo over plant errors, disturbances, designs, limits"
DESCRIPTION = (
    "Run the chosen controllers on many perturbed plants (the controllers keep the nominal "
    "model of the MJCF) and write results.parquet (one row per sample and controller), "
    "summary.md, plots/, worst.rrd and manifest.json. Controllers of the batch protocol "
    "(control_batch: one_step, lq, ct_pd, and a user's that has it) run in the batch engine; "
    "the others one sample at a time. An interrupted "
    "sweep keeps its finished samples; the same command resumes it."
)
# [controllers.LABEL] spec = "..", and the factory's keyword parameters.
CONFIG_TABLES = ("controllers",)
SUMMARY = "summary.md"
DEFAULT_CONTROLLERS = ("one_step", "lq", "ct_pd")
EPILOG = (
    "--vary KEY=SPEC, SPEC one of: a:b:n (grid of n values), v1,v2,... (listed values),\n"
    "uniform(a,b), normal(mu,sigma) (keys without bounds only) or truncnormal(mu,sigma,lo,hi)\n"
    "(Monte Carlo: --samples draws per grid point, --seed). Each key's range is the one\n"
    "simulate applies; a value outside it is refused before anything runs (exit 2).\n"
    "--vary tau_max sets the limit of each sample: give no --limits with it.\n"
    "Keys:\n" + keys_help() + "\n\nexample:\n"
    "  twolink sweep --vary payload=0:1:5 --vary delay=0:3:4 --limits 50,none --out runs/sweep\n"
)


class _Axes(argparse._AppendAction):
    """``--vary``, repeatable; the first one on the command line drops the defaults.

    argparse's append would add the flags to a ``--config`` file's ``vary`` list; here, as
    for every other option, the command line wins.
    """

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: str | Sequence[Any] | None,
        option_string: str | None = None,
    ) -> None:
        seen = f"_{self.dest}_from_command_line"
        if not getattr(namespace, seen, False):
            setattr(namespace, self.dest, None)
            setattr(namespace, seen, True)
        super().__call__(parser, namespace, values, option_string)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The sweep command's options."""
    add_config_arguments(parser)
    add_output(parser, Path("runs/sweep"))
    parser.add_argument(
        "--vary",
        action=_Axes,
        default=None,
        metavar="KEY=SPEC",
        help="a varied key (repeat for several; keys and SPEC forms below); on the command "
        "line they replace a --config file's vary list",
    )
    parser.add_argument(
        "--samples",
        type=whole,
        default=100,
        help="Monte Carlo draws per grid point (with uniform/normal keys) [default: 100]",
    )
    parser.add_argument(
        "--controllers",
        type=spec_list,
        default=None,
        help=f"comma-separated: built-ins from {','.join(CONTROLLER_TRACKS)}, or specs "
        f"({SPEC_HELP}), or labels of a --config file's [controllers.LABEL] tables "
        f"[default: the config file's, else {','.join(DEFAULT_CONTROLLERS)}]",
    )
    parser.add_argument(
        "--limits",
        type=names,
        default=["none"],
        help="torque limits [N m] of both joints, comma-separated, 'none' for no limit; each "
        "is a separate set of runs [default: none]",
    )
    parser.add_argument(
        "--maneuver",
        choices=sorted(descriptions(MANEUVERS_FILE)),
        default="paper",
        help="the move (a sample's q0_*/qd_* keys override it) [default: paper]",
    )
    parser.add_argument(
        "--duration", type=number, default=3.0, help="simulated time per run [s] [default: 3]"
    )
    add_control_every(parser, "; --delay counts these periods, the NMPC keeps its own period")
    g = parser.add_argument_group("execution")
    g.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="processes",
        help="local: this process; processes: a process pool; dask: dask.distributed "
        "(pip install -e '.[dask]') [default: processes]",
    )
    g.add_argument(
        "--workers",
        type=whole,
        default=None,
        help="processes (processes, or a Dask LocalCluster) [default: one per core]",
    )
    g.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (--executor dask) "
        "[default: a LocalCluster]",
    )
    g.add_argument(
        "--batch-samples",
        type=whole,
        default=BATCH_SAMPLES,
        help="samples per task of a controller with control_batch (one batch-engine call; the "
        f"others take {SCALAR_SAMPLES} per task) [default: {BATCH_SAMPLES}]",
    )
    g = parser.add_argument_group("outputs")
    g.add_argument(
        "--worst", type=count, default=5, help="runs replayed into worst.rrd [default: 5; 0: none]"
    )
    g.add_argument("--no-plots", action="store_true", help="skip plots/")
    add_quiet(parser)
    add_plant(parser)
    add_disturbances(parser)
    add_run_extras(parser)
    parser.epilog = EPILOG
    parser.formatter_class = KeepLinesFormatter


def spec_from_args(args: argparse.Namespace) -> SweepSpec:
    """The sweep the arguments describe, every value checked.

    Raises:
        ConfigError: naming the option and what would be valid.
    """
    from twolink_mj.experiments.catalog.controllers import CompareSettings
    from twolink_mj.experiments.catalog.maneuvers import MANEUVERS
    from twolink_mj.experiments.sweep.runner import SweepSpec
    from twolink_mj.experiments.sweep.task import SweepSettings

    if not args.vary:
        raise ConfigError("give at least one --vary KEY=SPEC (see twolink sweep --help)")
    axes = tuple(parse_axis(text) for text in args.vary)
    plant, dist = disturbances_from_args(args)
    if args.q_noise:
        import dataclasses

        dist = dataclasses.replace(dist, q_noise=args.q_noise)
    options = plant_options(args)
    settings = SweepSettings(
        maneuver=MANEUVERS[args.maneuver],
        compare=CompareSettings(
            duration=args.duration, band=args.band, band_reference=args.band_reference
        ),
        model_path=options.model_path,
        gravity=options.gravity,
        timestep=options.timestep,
        integrator=options.integrator,
        control_every=args.control_every,
        plant=plant,
        disturbances=dist,
        seed=args.seed,
    )
    chosen = entries(args.controllers, args.config, DEFAULT_CONTROLLERS)
    nominal = options.nominal()
    dt = float(options.build().opt.timestep)
    limits = parse_limits(args.limits)
    for entry in chosen:  # a user's controller makes its first call now, on the nominal arm
        m = settings.maneuver
        entry.probe(
            nominal, m.q_target, limits[0], settings.compare,
            timestep=dt, control_every=settings.control_every, q0=m.q0,
        )  # fmt: skip
    return SweepSpec(
        axes=axes,
        controllers=tuple(chosen),
        limits=limits,
        samples=args.samples,
        settings=settings,
        batch_samples=args.batch_samples,
    )


def _progress(quiet: bool) -> Callable[[int, int, float], None]:
    """The sweep's progress: runs done, rate and time left (:class:`Progress`)."""
    shown = Progress("sweep", "runs", quiet=quiet)
    first = True

    def progress(done: int, total: int, _elapsed: float) -> None:
        nonlocal first
        if first:  # the runs a resumed sweep already has do not count towards the rate
            shown.begin(done)
            first = False
        shown(done, total)

    return progress


def run(args: argparse.Namespace) -> int:
    """Validate everything, run (or resume) the sweep, write the outputs."""
    from twolink_mj.experiments.sweep.executors import check_executor
    from twolink_mj.experiments.sweep.runner import plan_tasks, run_sweep
    from twolink_mj.experiments.sweep.store import PLAN, RESULTS, check_plan
    from twolink_mj.runs.folder import check_writable, run_folder
    from twolink_mj.runs.staging import MANIFEST
    from twolink_mj.sim.trajectory import BATCH_ROW_BYTES, check_rows

    spec = spec_from_args(args)
    check_executor(args.executor, args.workers, args.scheduler)
    plan_tasks(spec)  # refuse bad samples before the folder is made
    timestep = float(spec.settings.options.build().opt.timestep)
    rows = args.duration / timestep + 1
    check_rows(rows, what="each run")
    check_rows(rows, runs=max(1, args.batch_samples), what="each batch", row_bytes=BATCH_ROW_BYTES)
    check_writable(args.out)
    if (Path(args.out) / PLAN).exists() and not args.overwrite:
        check_plan(Path(args.out), spec.plan())  # another sweep's folder is refused untouched
    with run_folder(args.out, COMMAND, overwrite=args.overwrite) as folder:
        out = folder.path
        if folder.replace:
            folder = folder.clear()  # --overwrite: the parts are written as the sweep goes
        check_plan(out, spec.plan())
        start = time.perf_counter()
        # The plan and the parts are written as the sweep goes (what a rerun resumes from);
        # the outputs are staged and swapped in together at the end (runs/staging.py).
        with folder.staged(parameters=spec.plan(), keep=(PLAN,)) as stage:
            outcome = run_sweep(
                spec, out, executor=args.executor, workers=args.workers, scheduler=args.scheduler,
                progress=_progress(args.quiet), results_dir=stage.dir,
            )  # fmt: skip
            _write_outputs(stage.dir, spec, outcome, args, time.perf_counter() - start)
            stage.commit()
    if outcome.interrupted:
        raise Interrupted(
            f"interrupted after {outcome.tasks_done} of {outcome.tasks_total} tasks; the "
            "finished ones are kept, run the same command to resume",
            None,
        )
    print(
        f"{outcome.table.num_rows} runs of {outcome.n_samples} samples in {outcome.wall_s:.1f} s"
        + (f" ({outcome.resumed} tasks resumed)" if outcome.resumed else "")
        + f"; wrote {out / RESULTS}, {out / SUMMARY}, {out / MANIFEST}"
    )
    return 0


def _worst_commands(spec: SweepSpec, outcome: SweepOutcome, k: int) -> str:
    """summary.md's last section: the worst runs, each as a ``twolink simulate`` command."""
    from twolink_mj.experiments.sweep.worst import simulate_command, worst_rows  # rerun

    entries = {c.name: c for c in spec.controllers}
    lines = []
    for rank, row in enumerate(worst_rows(outcome.table, k), start=1):
        command = simulate_command(row, outcome.keys, spec.settings, entries[row["controller"]])
        if command is None:
            continue
        lines.append(
            f"{rank}. {row['controller']}, τmax {row['limit']}, sample {row['sample']} "
            f"({row['status']}):\n\n    {command} --out runs/worst-{rank}\n"
        )
    if not lines:
        return ""
    return (
        "\n## The worst runs, one by one\n\nEach command runs that sample again as one run "
        "folder, bit for bit (add --video to render it, or twolink view it):\n\n" + "\n".join(lines)
    )


def _write_outputs(
    out: Path,
    spec: SweepSpec,
    outcome: SweepOutcome | None,
    args: argparse.Namespace,
    elapsed: float,
) -> None:
    # The writers bring in matplotlib: only now, not for --help.
    from twolink_mj.experiments.sweep.plots import write_plots
    from twolink_mj.experiments.sweep.store import PLAN, RESULTS
    from twolink_mj.experiments.sweep.summary import summary_markdown
    from twolink_mj.experiments.sweep.worst import WORST, write_worst  # rerun
    from twolink_mj.runs.staging import MANIFEST, manifest, write_json

    files: list[Path] = []
    status = "complete" if outcome is not None and outcome.complete else "interrupted"
    if outcome is not None and outcome.table.num_rows:
        title = f"Sweep: {', '.join(a.text() for a in spec.axes)}"
        if status != "complete":
            title += f" (interrupted: {outcome.tasks_done}/{outcome.tasks_total} tasks)"
        text = summary_markdown(outcome.table, outcome.keys, title=title)
        text += _worst_commands(spec, outcome, max(1, args.worst))
        files.append(write_text(out / SUMMARY, text))
        if not args.no_plots:
            files += write_plots(out, outcome.table, outcome.keys, settings=spec.settings)
        if args.worst and status == "complete":
            worst = write_worst(
                out / WORST,
                outcome.table,
                outcome.keys,
                spec.settings,
                spec.limits,
                {c.name: c for c in spec.controllers},
                k=args.worst,
            )
            if worst is not None:
                files.append(worst)
    info = manifest(
        spec.plan(),
        kind=COMMAND,
        status=status,
        runs=0 if outcome is None else outcome.table.num_rows,
        samples=None if outcome is None else outcome.n_samples,
        tasks={
            "total": None if outcome is None else outcome.tasks_total,
            "done": None if outcome is None else outcome.tasks_done,
            "resumed": None if outcome is None else outcome.resumed,
        },
        executor=args.executor,
        wall_time_s=round(elapsed, 3),
        files=[PLAN, *(RESULTS,) * (outcome is not None and outcome.table.num_rows > 0)]
        + [str(p.relative_to(out)) for p in files],
        resume="run the same command again to finish the remaining tasks"
        if status != "complete"
        else None,
    )
    write_json(out / MANIFEST, info)

"""The whole reproduction: run every design and study, then write the output folder.

``reproduce(out)`` writes ``table1.md``, ``table1.csv``, ``errata.md``, ``fig4.png`` ...
``fig9.png``, the chosen design's recording ``chosen-design.rrd`` (and its run files, from which
a video can be rendered) and a ``manifest.json`` listing them with the time it took.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from twolink_mj.experiments.paper.ahead import RunsAhead
from twolink_mj.experiments.paper.coriolis import MANEUVERS, ablation_configs, paper_and_asymmetric
from twolink_mj.experiments.paper.errata import Findings, errata_markdown
from twolink_mj.experiments.paper.gravity import (
    fitting_gravity,
    gravity_estimate,
    gravity_fit,
    interior_extrema,
)
from twolink_mj.experiments.paper.horizon import horizon_study
from twolink_mj.experiments.paper.overshoot import overshoot_readings
from twolink_mj.experiments.paper.runs import (
    CHOSEN_W0,
    GRAVITIES,
    PAPER_W0S,
    DesignRun,
    Runner,
    paper_config,
    run_designs,
)
from twolink_mj.experiments.paper.settling import (
    DIGITAL_1MS,
    HORIZON_SAMPLED,
    settling_candidates,
    variant_configs,
    variant_runs,
)
from twolink_mj.experiments.paper.table1 import (
    PublishedTable,
    Table1Row,
    csv_text,
    load_published,
    markdown,
    textbook_metrics,
)
from twolink_mj.runs.config import PAPER_W0, RunConfig
from twolink_mj.runs.folder import write_run
from twolink_mj.runs.staging import MANIFEST, atomic_write, manifest, write_json

if TYPE_CHECKING:
    from twolink_mj.experiments.paper.figures import FigureData

TABLE_MD = "table1.md"
TABLE_CSV = "table1.csv"
ERRATA = "errata.md"
RECORDING = "chosen-design.rrd"
CHOSEN_DIR = "chosen-design"
STAGES = len(GRAVITIES) + 3
"""How many lines ``reproduce`` logs: one as each stage starts (the designs under each g, the
variants, the ablation, the writing)."""


@dataclasses.dataclass(frozen=True)
class Reproduction:
    """A finished reproduction.

    Attributes:
        published: the printed Table I.
        runs: the designs' runs by g [m/s^2].
        rows: our Table I rows by g.
        findings: what the errata reports.
        chosen: the chosen design's run (w0 = 4 rad/s, the fitting g): Figs. 4-9, recording.
        figures: the plotted data of Figs. 4-9.
        files: every file written, in the order written.
        elapsed: wall time of the reproduction [s].
    """

    published: PublishedTable
    runs: dict[float, tuple[DesignRun, ...]]
    rows: dict[float, tuple[Table1Row, ...]]
    findings: Findings
    chosen: DesignRun
    figures: tuple[FigureData, ...]
    files: tuple[Path, ...]
    elapsed: float


def _write_text(path: Path, text: str) -> Path:
    def write(tmp: Path) -> None:
        tmp.write_text(text, encoding="utf-8")

    return atomic_write(path, write)


def planned_runs(gravity: float) -> list[RunConfig]:
    """Every closed loop :func:`study` runs when ``gravity`` [m/s^2] fits the table."""
    configs = [paper_config(w0, g) for g in GRAVITIES for w0 in PAPER_W0S]
    configs += [c for kind in variant_configs(PAPER_W0S, gravity).values() for c in kind]
    for q0, qd in MANEUVERS:
        configs += ablation_configs(q0, qd, PAPER_W0, gravity).values()
    return configs


def fitting_g() -> float:
    """The g [m/s^2] of :data:`GRAVITIES` that the printed torques fit (from the table alone)."""
    return fitting_gravity(gravity_estimate(load_published(), PAPER_W0S), GRAVITIES)


def study(
    log: Callable[[str], None] = lambda _: None,
    *,
    run: Runner | None = None,
    workers: int | None = None,
) -> tuple[PublishedTable, dict[float, tuple[DesignRun, ...]], Findings]:
    """Run the designs under every g and every study of the errata; writes nothing.

    Args:
        log: called with a line of progress at each stage.
        run: what runs a config; None runs them side by side in up to ``workers``
            processes, this one included [default: one per core] (:class:`RunsAhead`), with
            the same results.
        workers: see ``run``.
    """
    published = load_published()
    estimate = gravity_estimate(published, PAPER_W0S)
    g = fitting_gravity(estimate, GRAVITIES)
    with contextlib.ExitStack() as stack:
        if run is None:
            run = stack.enter_context(RunsAhead(planned_runs(g), workers=workers))
        runs = {}
        for gravity in GRAVITIES:
            log(f"running the {len(PAPER_W0S)} designs under g = {gravity:g} m/s²")
            runs[gravity] = run_designs(PAPER_W0S, gravity, run=run)
        fits = tuple(gravity_fit(published, runs[x]) for x in GRAVITIES)
        fit = next(x for x in fits if x.gravity == g)
        log(f"settling-time candidates (g = {g:g}): sampled and digital variants")
        variants = variant_runs(PAPER_W0S, g, run=run)
        log("Coriolis ablation")
        coriolis = paper_and_asymmetric(gravity=g, run=run)
    findings = Findings(
        published=published,
        horizon=horizon_study(published),
        estimate=estimate,
        fitting_gravity=g,
        fits=fits,
        digital_fit=gravity_fit(published, variants[DIGITAL_1MS]),
        interior=interior_extrema(published, fit, runs[g]),
        overshoot=overshoot_readings(published, runs[g], variants[DIGITAL_1MS]),
        settling=settling_candidates(published, runs[g], variants),
        horizon_sampled=variants[HORIZON_SAMPLED],
        coriolis=coriolis,
        timestep=float(runs[g][0].result.trajectory.timestep),
    )
    return published, runs, findings


def reproduce(out: str | Path, *, log: Callable[[str], None] = lambda _: None) -> Reproduction:
    """Run everything and write the output folder ``out`` (which must exist and be writable).

    Args:
        out: the output folder.
        log: called with a line of progress at each stage.
    """
    out = Path(out)
    start = time.perf_counter()
    g = fitting_g()
    chosen_config = paper_config(CHOSEN_W0, g)
    with RunsAhead(planned_runs(g), first=[chosen_config]) as run:
        # While the workers run the study, this process imports matplotlib and rerun (after
        # the workers have started: none of them needs either) and writes what the chosen
        # design's run alone makes: Figs. 4-9, its recording and its run folder.
        from twolink_mj.experiments.paper import figures
        from twolink_mj.viz.recording import write_recording

        res = run(chosen_config)
        fig_data = figures.figure_data(res.trajectory)
        fig_files = [figures.save(d, out) for d in fig_data]
        rrd = write_recording(
            out / RECORDING,
            res.trajectory,
            model=res.model,
            parameters=res.config.as_dict(),
            metrics=res.metrics,
            ideal=res.q_linear,
        )
        run_files = _write_chosen_run(out / CHOSEN_DIR, DesignRun(CHOSEN_W0, g, res))
        published, runs, findings = study(log, run=run)
    assert findings.fitting_gravity == g
    rows = {g: tuple(r.row for r in rs) for g, rs in runs.items()}
    textbook = [textbook_metrics(r.result.trajectory) for r in runs[g]]
    chosen = next(r for r in runs[g] if r.w0 == CHOSEN_W0)
    assert chosen.result is res
    log(f"writing tables, errata, Figs. 4-9 and the recording to {out}")
    files = [
        _write_text(out / TABLE_MD, markdown(published, rows, textbook, chosen_gravity=g)),
        _write_text(out / TABLE_CSV, csv_text(published, rows)),
        _write_text(out / ERRATA, errata_markdown(findings)),
        *fig_files,
        rrd,
        *run_files,
    ]
    elapsed = time.perf_counter() - start
    info = manifest(
        {
            "w0s_rad_s": list(PAPER_W0S),
            "gravities_m_s2": list(GRAVITIES),
            "fitting_gravity_m_s2": g,
            "chosen_w0_rad_s": CHOSEN_W0,
        },
        kind="reproduce-paper",
        status="complete",
        wall_time_s=round(elapsed, 3),
        files=[str(p.relative_to(out)) for p in files],
    )
    files.append(write_json(out / MANIFEST, info))
    return Reproduction(
        published, runs, rows, findings, chosen, fig_data, tuple(files), time.perf_counter() - start
    )


def _write_chosen_run(folder: Path, run: DesignRun) -> list[Path]:
    """The chosen design as a ``twolink simulate`` run folder (what the video renders from)."""
    folder.mkdir(parents=True, exist_ok=True)
    return write_run(folder, run.result)

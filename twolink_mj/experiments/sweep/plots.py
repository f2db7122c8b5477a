"""A sweep's figures: each metric against each varied key, and the success rate over two keys.

* ``plots/<metric>_vs_<key>.png``: the median and the 5–95 % band of the metric, per controller,
  over the key's values (a grid's values, or equal-width bins of the Monte Carlo draws); one
  panel per torque limit. Diverged runs are left out of the band and counted in the legend.
  Against ``delay``, a dashed line marks d*, the largest delay the paper's law tolerates on
  a perfect model under the default torque hold (:func:`delay_marks`,
  :mod:`twolink_mj.sim.delay_limit`).
* ``plots/success_<key1>_<key2>.png``: the success rate as a heat map over the first two varied
  keys, one panel per controller and limit.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray

from twolink_mj.experiments.sweep.space import SWEEP_KEYS
from twolink_mj.runs.staging import atomic_write

if TYPE_CHECKING:
    from twolink_mj.experiments.sweep.task import SweepSettings

# A vertical mark on the plots against a key: (x, label).
Mark = tuple[float, str]

PLOTS = "plots"
PLOT_METRICS = (
    ("max_offset", "max |offset| [rad]"),
    ("iae", "IAE, both joints [rad s]"),
    ("peak_tau", "peak |τ| [N m]"),
)
_MAX_LEVELS = 15
_BINS = 10
# At most this many d* lines (distinct designs and targets) on a delay plot.
_MAX_MARKS = 4


def _panel(row: Mapping[str, Any]) -> str:
    """The panel a row goes in: its torque limit, or one panel when ``tau_max`` is varied."""
    return "varied" if "tau_max" in row else str(row["limit"])


def _title(lim: str) -> str:
    return {"none": "no torque limit", "varied": "τmax varied"}.get(lim, f"τmax = {lim} N m")


def levels(values: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """(centres, index of each value's level): the distinct values if few, else equal bins."""
    unique = np.unique(values)
    if unique.size <= _MAX_LEVELS:
        return unique, np.searchsorted(unique, values)
    edges = np.linspace(values.min(), values.max(), _BINS + 1)
    idx = np.clip(np.digitize(values, edges[1:-1]), 0, _BINS - 1)
    return 0.5 * (edges[1:] + edges[:-1]), idx


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))


def _label(key: str) -> str:
    info = SWEEP_KEYS.get(key)
    return f"{key} [{info.unit}]" if info is not None else key


def delay_marks(settings: SweepSettings, rows: Sequence[Mapping[str, Any]]) -> list[Mark]:
    """d* [control periods] of each design and target among ``rows``, for the delay plots.

    The paper's law on a perfect model under ``hold="torque"`` (what a sweep runs), linearised
    at the target (:func:`twolink_mj.sim.delay_limit.largest_stable_delay`), at the sweep's
    control period: a small-signal limit, which a large swing can break below it. None when
    the plant's gravity is varied (then the model is not the plant).
    """
    from twolink_mj.plant.builder import nominal_params
    from twolink_mj.plant.mjcf import load_model
    from twolink_mj.runs.config import paper_joints
    from twolink_mj.sim.delay_limit import largest_stable_delay

    if not rows or "gravity" in rows[0]:
        return []
    model = load_model(settings.model_path, gravity=settings.gravity, timestep=settings.timestep)
    period = settings.control_every * float(model.opt.timestep)
    params = nominal_params(settings.model_path, gravity=settings.gravity)
    design = settings.compare.joints[0]
    m = settings.maneuver
    combos = dict.fromkeys(
        (
            float(r.get("w0", design.w0)),
            float(r.get("zeta", design.zeta)),
            float(r.get("qd_1", m.q_target[0])),
            float(r.get("qd_2", m.q_target[1])),
        )
        for r in rows
    )
    if len(combos) > _MAX_MARKS:
        return []
    marks = []
    for w0, zeta, qd1, qd2 in combos:
        d = largest_stable_delay(params, paper_joints(w0, zeta), (qd1, qd2), period)
        label = f"d* = {d} (paper's law linearised at θd, w0 = {w0:g}, ζ = {zeta:.3g}, torque hold)"
        marks.append((float(d), label))
    return marks


def metric_figure(
    rows: Sequence[dict[str, Any]],
    key: str,
    metric: str,
    ylabel: str,
    *,
    marks: Sequence[Mark] = (),
) -> Figure:
    """Median and 5–95 % band of ``metric`` against ``key``, per controller and limit.

    ``marks``: dashed vertical lines at x, labelled in the legend (d* on a delay plot).
    """
    limits = list(dict.fromkeys(_panel(r) for r in rows))
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    fig = Figure(figsize=(5.0 * len(limits), 3.8), layout="constrained")
    axes = fig.subplots(1, len(limits), squeeze=False)[0]
    centres, idx = levels(np.array([r[key] for r in rows], dtype=float))
    y = np.array([np.nan if r[metric] is None else r[metric] for r in rows], dtype=float)
    ok = np.array([r["status"] == "complete" for r in rows]) & np.isfinite(y)
    for ax, lim in zip(axes, limits, strict=True):
        for c, ctrl in enumerate(controllers):
            mine = np.array([_panel(r) == lim and r["controller"] == ctrl for r in rows])
            med, lo, hi = (np.full(centres.size, np.nan) for _ in range(3))
            for i in range(centres.size):
                sel = y[mine & ok & (idx == i)]
                if sel.size:
                    lo[i], med[i], hi[i] = np.percentile(sel, [5, 50, 95])
            lost = int(np.sum(mine & ~ok))
            color = f"C{c}"
            label = ctrl + (f" ({lost} diverged/failed)" if lost else "")
            ax.plot(centres, med, "-o", color=color, ms=3, label=label)
            ax.fill_between(centres, lo, hi, color=color, alpha=0.2, lw=0)
        for x, text in marks:
            ax.axvline(x, color="k", ls="--", lw=1, label=text)
        ax.set_title(_title(lim))
        ax.set_xlabel(_label(key))
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    return fig


def metric_plot(
    rows: Sequence[dict[str, Any]],
    key: str,
    metric: str,
    ylabel: str,
    path: Path,
    *,
    marks: Sequence[Mark] = (),
) -> Path:
    """:func:`metric_figure` saved as a png at ``path``."""
    return _save(metric_figure(rows, key, metric, ylabel, marks=marks), path)


def success_map(rows: Sequence[dict[str, Any]], keys: tuple[str, str], path: Path) -> Path:
    """Success rate over two keys, one panel per (controller, limit)."""
    pairs = list(dict.fromkeys((r["controller"], _panel(r)) for r in rows))
    ncols = min(4, len(pairs))
    nrows = -(-len(pairs) // ncols)
    fig = Figure(figsize=(3.6 * ncols, 3.2 * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    xs = np.array([r[keys[0]] for r in rows], dtype=float)
    ys = np.array([r[keys[1]] for r in rows], dtype=float)
    cx, ix = levels(xs)
    cy, iy = levels(ys)
    image = None
    for ax, (ctrl, lim) in zip(axes, pairs, strict=False):
        sel = np.array([r["controller"] == ctrl and _panel(r) == lim for r in rows])
        ok = np.array([bool(r["settled"]) for r in rows])
        rate = np.full((cy.size, cx.size), np.nan)
        for a in range(cx.size):
            for b in range(cy.size):
                cell = sel & (ix == a) & (iy == b)
                if cell.any():
                    rate[b, a] = 100.0 * ok[cell].mean()
        image = ax.imshow(
            rate, origin="lower", aspect="auto", vmin=0, vmax=100, cmap="viridis",
            extent=(-0.5, cx.size - 0.5, -0.5, cy.size - 0.5),
        )  # fmt: skip
        ax.set_xticks(range(cx.size), [f"{v:.3g}" for v in cx], rotation=60, fontsize=6)
        ax.set_yticks(range(cy.size), [f"{v:.3g}" for v in cy], fontsize=6)
        ax.set_title(f"{ctrl}, {_title(lim)}", fontsize=8)
        ax.set_xlabel(_label(keys[0]), fontsize=7)
        ax.set_ylabel(_label(keys[1]), fontsize=7)
    for ax in axes[len(pairs) :]:
        ax.set_visible(False)
    if image is not None:
        fig.colorbar(image, ax=list(axes[: len(pairs)]), label="success [%]")
    return _save(fig, path)


def write_plots(
    out: str | Path, table: pa.Table, keys: Sequence[str], *, settings: SweepSettings | None = None
) -> list[Path]:
    """Every figure of the module docstring into ``out/plots/``.

    ``settings``: the sweep's, for d* on the delay plots (none drawn without them).
    """
    out = Path(out)
    rows = table.to_pylist()
    if not rows or not keys:
        return []
    folder = out / PLOTS
    folder.mkdir(exist_ok=True)
    files = []
    for key in keys:
        marks = delay_marks(settings, rows) if key == "delay" and settings is not None else []
        for metric, ylabel in PLOT_METRICS:
            path = folder / f"{metric}_vs_{key}.png"
            files.append(metric_plot(rows, key, metric, ylabel, path, marks=marks))
    if len(keys) >= 2:
        pair = (keys[0], keys[1])
        files.append(success_map(rows, pair, folder / f"success_{pair[0]}_{pair[1]}.png"))
    return files

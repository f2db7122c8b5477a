"""Figs. 4-9 of the paper for one run: first the plotted data, then the drawing.

:func:`figure_data` builds every curve as arrays (what a test can compare with the trajectory);
:func:`draw` hands exactly those arrays to matplotlib (Agg canvas, no pyplot state); :func:`save`
writes the PNG atomically.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray

from twolink_mj.errors import ConfigError
from twolink_mj.runs.config import PAPER_DURATION
from twolink_mj.runs.staging import atomic_write
from twolink_mj.sim.trajectory import Trajectory

Array = NDArray[np.float64]

# The paper's time axes run 0-3 s; Fig. 4's axes span -2...2 m.
TIME_SPAN = (0.0, PAPER_DURATION)
WORKSPACE = (-2.0, 2.0)
DPI = 120
SIZE_IN = (6.4, 4.8)


@dataclasses.dataclass(frozen=True)
class Series:
    """One curve.

    Attributes:
        label: legend text.
        x: abscissae, (n,).
        y: ordinates, (n,).
        style: matplotlib format string (``"-"``, ``"--"``, ``"o-"``...).
    """

    label: str
    x: Array
    y: Array
    style: str = "-"

    def __post_init__(self) -> None:
        if self.x.shape != self.y.shape or self.x.ndim != 1:
            raise ValueError(
                f"series {self.label!r}: x {self.x.shape} and y {self.y.shape} "
                "must be equal 1-D shapes"
            )


@dataclasses.dataclass(frozen=True)
class FigureData:
    """Everything one figure shows.

    Attributes:
        name: file stem (``"fig4"`` ...).
        title: the paper's caption.
        xlabel: x-axis label with unit.
        ylabel: y-axis label with unit.
        series: the curves, drawn in order.
        xlim: x-axis range.
        ylim: y-axis range, or None to fit the data.
        equal_aspect: True for the workspace plot.
    """

    name: str
    title: str
    xlabel: str
    ylabel: str
    series: tuple[Series, ...]
    xlim: tuple[float, float]
    ylim: tuple[float, float] | None = None
    equal_aspect: bool = False


def _arm(elbow: Array, tip: Array) -> tuple[Array, Array]:
    """The arm as a polyline base -> elbow -> tip: (x, y), each (3,)."""
    return np.array([0.0, elbow[0], tip[0]]), np.array([0.0, elbow[1], tip[1]])


def figure_data(traj: Trajectory) -> tuple[FigureData, ...]:
    """The data of Figs. 4-9 for ``traj``, restricted to the paper's 0-3 s.

    Returns:
        Six figures: the end-effector path with the arm at start and end (4), θ1 and θ1d (5),
        θ2 and θ2d (6), v (7), τ (8) and the errors e = θd - θ (9).
    """
    if traj.v is None:
        raise ConfigError("the paper's figures need a run that records v (the paper's controller)")
    v = traj.v
    keep = traj.t <= TIME_SPAN[1] + 0.5 * traj.timestep
    t = traj.t[keep]
    q, qd = traj.q[keep], traj.q_target[keep]
    tip = traj.tip[keep]
    last = int(np.flatnonzero(keep)[-1])
    start_x, start_y = _arm(traj.elbow[0], traj.tip[0])
    end_x, end_y = _arm(traj.elbow[last], traj.tip[last])
    err = qd - q
    fig4 = FigureData(
        "fig4",
        "Fig. 4. The end effector reaches its objective point",
        "position along X [m]",
        "position along Y [m]",
        (
            Series("end-effector path", tip[:, 0], tip[:, 1], "-"),
            Series("arm at t = 0", start_x, start_y, "o--"),
            Series(f"arm at t = {t[-1]:g} s", end_x, end_y, "o-"),
            Series("base", np.array([0.0]), np.array([0.0]), "ks"),
        ),
        xlim=WORKSPACE,
        ylim=WORKSPACE,
        equal_aspect=True,
    )
    time = "time [s]"
    return (
        fig4,
        FigureData(
            "fig5",
            "Fig. 5. Real and desired orientation of link 1",
            time,
            "θ1 and θ1d [rad]",
            (Series("θ1", t, q[:, 0]), Series("θ1d", t, qd[:, 0], "--")),
            TIME_SPAN,
        ),
        FigureData(
            "fig6",
            "Fig. 6. Real and desired orientation of link 2",
            time,
            "θ2 and θ2d [rad]",
            (Series("θ2", t, q[:, 1]), Series("θ2d", t, qd[:, 1], "--")),
            TIME_SPAN,
        ),
        FigureData(
            "fig7",
            "Fig. 7. Synthetic controls",
            time,
            "v1 and v2 [rad/s²]",
            (Series("v1", t, v[keep, 0]), Series("v2", t, v[keep, 1], "--")),
            TIME_SPAN,
        ),
        FigureData(
            "fig8",
            "Fig. 8. Torques",
            time,
            "τ1 and τ2 [N·m]",
            (Series("τ1", t, traj.tau[keep, 0]), Series("τ2", t, traj.tau[keep, 1], "--")),
            TIME_SPAN,
        ),
        FigureData(
            "fig9",
            "Fig. 9. Errors in the joint angles",
            time,
            "e1 and e2 [rad]",
            (Series("e1", t, err[:, 0]), Series("e2", t, err[:, 1], "--")),
            TIME_SPAN,
        ),
    )


def draw(data: FigureData) -> Figure:
    """A matplotlib figure (on an Agg canvas) that plots exactly ``data``'s arrays."""
    fig = Figure(figsize=SIZE_IN, dpi=DPI)
    FigureCanvasAgg(fig)
    # Fixed margins rather than a layout engine, which would draw every figure twice.
    fig.subplots_adjust(left=0.13, right=0.96, bottom=0.11, top=0.92)
    ax = fig.add_subplot()
    for s in data.series:
        ax.plot(s.x, s.y, s.style, label=s.label)
    ax.set_title(data.title)
    ax.set_xlabel(data.xlabel)
    ax.set_ylabel(data.ylabel)
    ax.set_xlim(*data.xlim)
    if data.ylim is not None:
        ax.set_ylim(*data.ylim)
    if data.equal_aspect:
        ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return fig


def save(data: FigureData, folder: str | Path) -> Path:
    """Draw ``data`` and write ``folder / <name>.png`` atomically."""
    folder = Path(folder)
    fig = draw(data)
    # zlib's fastest level: the pixels of the default level 6, sooner; files ~18 % larger.
    return atomic_write(
        folder / f"{data.name}.png",
        lambda tmp: fig.savefig(tmp, format="png", pil_kwargs={"compress_level": 1}),
    )

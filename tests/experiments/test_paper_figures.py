"""Figs. 4-9: the plotted data is the trajectory's, matplotlib gets exactly it, PNGs are drawn."""

from __future__ import annotations

import matplotlib.image
import numpy as np
import pytest

from twolink_mj.experiments.paper.figures import draw, figure_data, save
from twolink_mj.experiments.paper.runs import paper_config
from twolink_mj.runs.config import execute


@pytest.fixture(scope="module")
def traj():
    return execute(paper_config(4.0, 10.0)).trajectory


@pytest.fixture(scope="module")
def figs(traj):
    return {f.name: f for f in figure_data(traj)}


def test_figure_data_is_the_trajectory(traj, figs):
    assert sorted(figs) == [f"fig{i}" for i in range(4, 10)]
    n = traj.n
    assert traj.t[-1] == pytest.approx(3.0)
    expect = {
        "fig5": [(traj.t, traj.q[:, 0]), (traj.t, traj.q_target[:, 0])],
        "fig6": [(traj.t, traj.q[:, 1]), (traj.t, traj.q_target[:, 1])],
        "fig7": [(traj.t, traj.v[:, 0]), (traj.t, traj.v[:, 1])],
        "fig8": [(traj.t, traj.tau[:, 0]), (traj.t, traj.tau[:, 1])],
        "fig9": [
            (traj.t, traj.q_target[:, 0] - traj.q[:, 0]),
            (traj.t, traj.q_target[:, 1] - traj.q[:, 1]),
        ],
    }
    for name, curves in expect.items():
        series = figs[name].series
        assert len(series) == len(curves)
        for s, (x, y) in zip(series, curves, strict=True):
            assert s.x.shape == (n,)
            np.testing.assert_array_equal(s.x, x)
            np.testing.assert_array_equal(s.y, y)
        assert figs[name].xlim == (0.0, 3.0)
    path, start, end, base = figs["fig4"].series
    np.testing.assert_array_equal(path.x, traj.tip[:, 0])
    np.testing.assert_array_equal(path.y, traj.tip[:, 1])
    # The arm is drawn base -> elbow -> tip; the paper's start (1, 1) and end (-1, 1) tips.
    np.testing.assert_allclose(np.c_[start.x, start.y], [[0, 0], traj.elbow[0], traj.tip[0]])
    np.testing.assert_allclose(np.c_[end.x, end.y], [[0, 0], traj.elbow[-1], traj.tip[-1]])
    np.testing.assert_allclose(traj.tip[0], [1.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(traj.tip[-1], [-1.0, 1.0], atol=1e-3)
    assert (base.x[0], base.y[0]) == (0.0, 0.0)


def test_matplotlib_gets_exactly_that_data(figs):
    for data in figs.values():
        fig = draw(data)
        (ax,) = fig.axes
        lines = ax.get_lines()
        assert len(lines) == len(data.series)
        for line, s in zip(lines, data.series, strict=True):
            np.testing.assert_array_equal(line.get_xdata(), s.x)
            np.testing.assert_array_equal(line.get_ydata(), s.y)
            assert line.get_label() == s.label
        assert "[" in ax.get_xlabel() and "[" in ax.get_ylabel()  # units
        assert ax.get_xlim() == pytest.approx(data.xlim)


def test_each_png_exists_and_is_not_blank(figs, tmp_path):
    for data in figs.values():
        path = save(data, tmp_path)
        assert path == tmp_path / f"{data.name}.png"
        img = matplotlib.image.imread(path)
        assert img.shape[0] > 100 and img.shape[1] > 100
        rgb = np.round(255 * img[..., :3]).astype(np.int64).reshape(-1, 3)
        packed = (rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]
        # A blank canvas has one colour; a plot has axes, text and coloured curves.
        assert len(np.unique(packed)) > 50
        assert rgb.std() > 10
        # The file holds exactly the pixels matplotlib draws (PNG is lossless at any level).
        canvas = draw(data).canvas
        canvas.draw()
        drawn = np.asarray(canvas.buffer_rgba())
        np.testing.assert_array_equal(np.round(255 * img).astype(np.uint8), drawn)
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"fig{i}.png" for i in range(4, 10)]

"""The comparison's pictures: overlay figures drawn from the runs' own arrays, the violation
figure's words when nothing was violated, and the recording's tabs and colours."""

from __future__ import annotations

import dataclasses

import matplotlib.pyplot as plt
import numpy as np
import pytest
from rerun.chunk import RrdReader

from twolink_mj.experiments.catalog.controllers import CONTROLLERS, CompareSettings
from twolink_mj.experiments.catalog.maneuvers import TRACKING_TASKS
from twolink_mj.experiments.compare.colors import controller_color, controller_colors, mpl
from twolink_mj.experiments.compare.overlays import overlay_figure, overlay_panels, write_overlays
from twolink_mj.experiments.compare.plots import no_violation_figure, violated, write_figures
from twolink_mj.experiments.compare.recording import compare_blueprint, write_compare_recording
from twolink_mj.experiments.compare.runner import parse_limits, run_comparison


@pytest.fixture(scope="module")
def runs(model):
    return run_comparison(
        model,
        maneuvers=["paper", "small"],
        limits=parse_limits(["50", "none"]),
        controllers=["one_step", "mpc", "lq"],
        settings=CompareSettings(duration=1.0),
    )


@pytest.fixture(scope="module")
def move_figures(runs, tmp_path_factory):
    """The comparison's figures for the move runs alone, drawn once for the tests below."""
    out = tmp_path_factory.mktemp("figures")
    return out, write_figures(out, [r.summary() for r in runs])


def test_each_controller_has_its_own_colour_whatever_the_subset():
    colors = controller_colors(CONTROLLERS)
    assert len(set(colors.values())) == len(CONTROLLERS)
    assert controller_colors(["lq", "mpc"]) == {"lq": colors["lq"], "mpc": colors["mpc"]}


def test_overlay_arrays_are_the_trajectories(runs):
    panels = overlay_panels(runs)
    assert list(panels) == ["paper", "small"]
    by_name = {r.name: r for r in runs}
    for maneuver, rows in panels.items():
        assert [p.limit for p in rows] == ["50", "none"]
        for panel in rows:
            assert panel.tau_max == (None if panel.limit == "none" else (50.0, 50.0))
            assert [c.controller for c in panel.curves] == ["one_step", "mpc", "lq"]
            for c in panel.curves:
                traj = by_name[f"{maneuver}/tau_{panel.limit}/{c.controller}"].trajectory
                np.testing.assert_array_equal(c.t, traj.t)
                np.testing.assert_array_equal(c.q, traj.q)
                np.testing.assert_array_equal(c.tau, traj.tau_applied)
                np.testing.assert_array_equal(c.q_target, traj.q_target)


def test_the_figure_draws_those_arrays_in_each_controllers_colour_and_the_limit(runs):
    rows = overlay_panels(runs)["paper"]
    fig = overlay_figure(rows)
    try:
        axes = np.array(fig.axes).reshape(len(rows), 4)
        for panel, row in zip(rows, axes, strict=True):
            for k, ax in enumerate(row):
                j, kind = k % 2, ("q" if k < 2 else "tau")
                lines = {ln.get_label(): ln for ln in ax.get_lines()}
                for c in panel.curves:
                    line = lines[c.controller]
                    np.testing.assert_array_equal(line.get_xdata(), c.t)
                    np.testing.assert_array_equal(line.get_ydata(), getattr(c, kind)[:, j])
                    assert line.get_color() == mpl(controller_color(c.controller))
                flat = [ln for ln in ax.get_lines() if len(set(ln.get_ydata())) == 1]
                levels = sorted(float(ln.get_ydata()[0]) for ln in flat)
                if kind == "tau" and panel.tau_max is not None:
                    assert levels == [-panel.tau_max[j], panel.tau_max[j]]
                elif kind == "q":
                    np.testing.assert_array_equal(
                        lines["θd"].get_ydata(), panel.curves[0].q_target[:, j]
                    )
        assert sorted(t.get_text() for t in fig.legends[0].get_texts())[:3] == sorted(
            ["one_step", "mpc", "lq"]
        )
    finally:
        plt.close(fig)


def test_violation_png_says_none_when_nothing_was_violated(runs, move_figures):
    summaries = [r.summary() for r in runs]
    assert not violated(summaries)  # the box clips what the controllers command here
    out, paths = move_figures
    assert (out / "violation.png") in paths
    fig = no_violation_figure(summaries)
    try:
        texts = [t.get_text() for t in fig.texts]
        assert texts[0] == "no violation in any run"
        assert "all 6 runs with one (6 without a limit)" in texts[1]
        assert not [ax for ax in fig.axes if ax.patches]  # no bars
    finally:
        plt.close(fig)
    bad = [dataclasses.replace(summaries[0], violation_cmd=0.5), *summaries[1:]]
    assert violated(bad)


def test_overlays_are_written_per_maneuver(runs, tmp_path):
    # Slow by nature: two overlay figures of 2 x 4 panels, drawn and saved (matplotlib).
    paths = write_overlays(tmp_path, runs)
    assert [p.name for p in paths] == ["overlay_paper.png", "overlay_small.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)


def _packed(rgb) -> int:
    r, g, b = rgb
    return (r << 24) | (g << 16) | (b << 8) | 255


def test_recording_has_a_tab_per_maneuver_and_limit_with_coloured_runs(runs, tmp_path):
    tabs = compare_blueprint(runs).root_container
    assert [t.name for t in tabs.contents] == [
        "paper · τmax 50", "paper · τmax none", "small · τmax 50", "small · τmax none"
    ]  # fmt: skip
    path = write_compare_recording(tmp_path / "compare.rrd", runs)
    chunks = list(RrdReader(path).stream().to_chunks())
    entities = {str(c.entity_path) for c in chunks}
    static = {str(c.entity_path): c.to_record_batch().to_pydict() for c in chunks if c.is_static}
    for run in runs:
        prefix = f"/runs/{run.name}"
        for sub in ("plots/angle/joint1", "plots/tau_applied/joint2", "world/tip_trail"):
            assert f"{prefix}/{sub}" in entities, (prefix, sub)
        # One colour per controller, in the plots and the trail alike.
        want = [[_packed(controller_color(run.controller))]]
        plot = static[f"{prefix}/plots/angle/joint1"]
        assert plot["SeriesLines:colors"] == want and plot["SeriesLines:names"] == [
            [run.controller]
        ]
        assert static[f"{prefix}/world/tip_trail"]["Points3D:colors"] == want
    for m in ("paper", "small"):
        assert f"/runs/{m}/tau_50/limit/joint1" in entities
        (table,) = static[f"/runs/{m}/tau_none/table"]["TextDocument:text"][0]
        assert "settle 1 [s]" in table and "peak τ1 (abs) [N·m]" in table
        assert f"/runs/{m}/tau_none/limit/joint1" not in entities


def test_tracking_tasks_get_their_own_figure_and_stay_out_of_settling(
    model, runs, move_figures, tmp_path
):
    # Slow by nature: every figure is drawn for the moves and the tracking task together (the
    # moves alone are move_figures, shared with the test above).
    track = run_comparison(
        model,
        maneuvers=["track_circle"],
        limits=parse_limits(["none"]),
        controllers=["one_step"],
        settings=CompareSettings(duration=0.5),
        catalog=TRACKING_TASKS,
    )
    summaries = [r.summary() for r in track]
    assert all(np.isfinite(max(s.track_rms)) and max(s.track_rms) < 0.01 for s in summaries)
    files = {p.name for p in write_figures(tmp_path, summaries + [r.summary() for r in runs])}
    assert "tracking.png" in files
    names = {p.name for p in move_figures[1]}
    assert "tracking.png" not in names and "settling_overshoot.png" in names

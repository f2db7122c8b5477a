"""The comparison: its table against the runs' own metrics, its files, and `twolink compare`."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from rerun.chunk import RrdReader

from twolink_mj.cli.main import main
from twolink_mj.errors import ConfigError
from twolink_mj.experiments.catalog.controllers import CompareSettings
from twolink_mj.experiments.compare.recording import write_compare_recording
from twolink_mj.experiments.compare.runner import parse_limits, run_comparison
from twolink_mj.experiments.compare.table import table_csv, table_markdown
from twolink_mj.plant.torque_box import TorqueLimits
from twolink_mj.sim.metrics import run_metrics


@pytest.fixture(scope="module")
def runs(model):
    return run_comparison(
        model,
        maneuvers=["paper", "small"],
        limits=parse_limits(["50", "none"]),
        controllers=["one_step", "mpc", "lq"],
        settings=CompareSettings(duration=1.5),
    )


def test_every_combination_runs_once_in_order(runs):
    names = [r.name for r in runs]
    assert len(names) == len(set(names)) == 2 * 2 * 3
    assert names[0] == "paper/tau_50/one_step" and names[-1] == "small/tau_none/lq"


def test_summaries_agree_with_the_trajectories(runs):
    for run in runs:
        s = run.summary()
        traj = run.trajectory
        metrics = run_metrics(traj)
        assert s.settling == tuple(j.settling_time for j in metrics.joints)
        assert s.offset == tuple(j.offset for j in metrics.joints)
        # offset: the mean of θd - θ over the last 10 % of the rows, from the arrays.
        k = -(-traj.n // 10)
        assert s.offset == pytest.approx(tuple(np.mean(traj.q_target[-k:] - traj.q[-k:], axis=0)))
        assert s.peak_tau == pytest.approx(tuple(np.abs(traj.tau_applied).max(axis=0)))
        assert s.period_ms == pytest.approx(1.0)
        if run.limits is None:
            assert math.isnan(s.violation_cmd) and s.at_limit_pct == 0.0
        else:
            assert s.violation_cmd == 0.0 and s.violation_applied == 0.0
            assert max(s.peak_tau) <= 50.0 + 1e-9
        # The small maneuver never reaches 50 N m; the paper's does, for every controller.
        if run.maneuver.name == "small":
            assert s.at_limit_pct == 0.0
        elif run.limits is not None:
            assert s.at_limit_pct > 5.0 and s.peak_tau[0] == pytest.approx(50.0)


def test_tables_hold_every_run(runs):
    summaries = [r.summary() for r in runs]
    md = table_markdown(summaries).splitlines()
    assert len(md) == 2 + len(runs)
    head = [c.strip() for c in md[0].strip("|").split("|")]
    # Each joint's offset sits beside its settling time.
    assert head[head.index("settle 1 [s]") + 1] == "offset 1 [rad]"
    assert head[head.index("settle 2 [s]") + 1] == "offset 2 [rad]"
    rows = list(csv.DictReader(table_csv(summaries).splitlines()))
    assert [(r["maneuver"], r["limit"], r["controller"]) for r in rows] == [
        (s.maneuver, s.limit, s.controller) for s in summaries
    ]
    for row, s in zip(rows, summaries, strict=True):
        assert float(row["settle1"]) == s.settling[0]
        assert float(row["offset2"]) == s.offset[1]
        assert (row["violation_cmd"] == "") == (s.limit == "none")


def test_recording_holds_every_run(runs, tmp_path):
    path = write_compare_recording(tmp_path / "compare.rrd", runs)
    entities = {str(c.entity_path) for c in RrdReader(path).stream().to_chunks()}
    for run in runs:
        assert any(e.startswith(f"/runs/{run.name}/") and "compute_us" in e for e in entities)


def test_bad_limits_are_refused():
    assert parse_limits(["none", "100"]) == (None, TorqueLimits((100.0, 100.0)))
    with pytest.raises(ConfigError, match="'abc'"):
        parse_limits(["abc"])
    with pytest.raises(ConfigError, match="tau_max"):
        parse_limits(["-5"])


def test_cli_quick_writes_table_plots_and_recording(tmp_path, capsys):
    # Slow by nature: the one end-to-end `twolink compare --quick` (NMPC included) that
    # checks the whole output folder: table, figures, overlays, recording.
    out = tmp_path / "cmp"
    code = main(["compare", "--quick", "--out", str(out), "--controllers", "one_step,mpc_n1,nmpc"])
    assert code == 0
    for name in (
        "table.md",
        "table.csv",
        "manifest.json",
        "compare.rrd",
        "settling_overshoot.png",
        "torque.png",
        "violation.png",
        "compute.png",
    ):
        assert (out / name).stat().st_size > 0, name
    assert (out / "compute.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader((out / "table.csv").read_text().splitlines()))
    assert len(rows) == 2 * 3
    nmpc = [r for r in rows if r["controller"] == "nmpc"]
    assert all(float(r["period_ms"]) == 20.0 and r["failures"] == "0" for r in nmpc)
    assert "| paper | 50 | nmpc |" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, message",
    [
        (["--limits", "0"], "tau_max"),
        (["--controllers", "mpc,pid"], "unknown controller 'pid'"),
        (["--maneuvers", "loop"], "unknown maneuver ['loop']"),
        (["--mpc-control-horizon", "30"], "Nu = 30"),
        (["--nmpc-period", "0.0105"], "whole multiple"),
    ],
)
def test_cli_refuses_bad_input_before_writing(tmp_path, capsys, args, message):
    out = tmp_path / "cmp"
    assert main(["compare", "--quick", "--out", str(out), *args]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists() or not any(out.iterdir())


def test_fast_quintic_row_is_measured_against_theta_d_of_t(model):
    # The 0.8 s quintic ends on θd; its offset and final error are the tracking error at the
    # end (not π, the distance from θd(0)), and a step's settling / overshoot read "n/a".
    from twolink_mj.experiments.catalog.maneuvers import TRACKING_TASKS
    from twolink_mj.experiments.compare.runner import run_comparison
    from twolink_mj.experiments.compare.table import table_csv, table_markdown

    (run,) = run_comparison(
        model,
        maneuvers=["track_fast_quintic"],
        limits=parse_limits(["none"]),
        controllers=["one_step"],
        settings=CompareSettings(duration=2.0),
        catalog=TRACKING_TASKS,
    )
    s = run.summary()
    traj = run.trajectory
    err = traj.q_target - traj.q
    assert s.moving and not np.any(np.isfinite(s.settling))
    assert max(abs(x) for x in s.offset) < 1e-3  # measured 1.1e-4 rad, 1.8-2 s
    assert (
        s.final_error == pytest.approx(np.max(np.abs(err[-1])), abs=1e-15) and s.final_error < 1e-4
    )
    row = table_markdown([s]).splitlines()[2].split(" | ")
    assert row[4] == "n/a" and row[8] == "n/a"  # settle 1, OS 1
    assert table_csv([s]).splitlines()[1].split(",")[4] == ""

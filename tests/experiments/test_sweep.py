"""``twolink sweep``: axes and samples, rows equal to single runs, executors, resume, bad input."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from twolink_mj.cli.main import main
from twolink_mj.errors import ConfigError
from twolink_mj.experiments.catalog.controllers import CONTROLLERS, CompareSettings
from twolink_mj.experiments.catalog.maneuvers import MANEUVERS
from twolink_mj.experiments.sweep.runner import SweepSpec, plan_tasks, run_sweep
from twolink_mj.experiments.sweep.space import parse_axis, sample_table
from twolink_mj.experiments.sweep.task import SweepSettings, sample_seed
from twolink_mj.plant.builder import build_plant, nominal_params
from twolink_mj.plant.perturbation import PlantPerturbation
from twolink_mj.plant.torque_box import TorqueLimits
from twolink_mj.sim.closed_loop import simulate
from twolink_mj.sim.disturbance import Disturbances
from twolink_mj.sim.metrics import run_metrics
from twolink_mj.sim.trajectory import InitialState

SHORT = CompareSettings(duration=0.6)


def _settings(**kw) -> SweepSettings:
    return SweepSettings(maneuver=MANEUVERS["paper"], compare=SHORT, **kw)


def test_axes_parse_grids_lists_and_distributions():
    assert parse_axis("mass2=0.5:1.5:3").values == (0.5, 1.0, 1.5)
    assert parse_axis("delay=0:3:4").values == (0.0, 1.0, 2.0, 3.0)
    assert parse_axis("tau_max=50,100").values == (50.0, 100.0)
    u = parse_axis("payload=uniform(0, 1)")
    assert (u.kind, u.values) == ("uniform", (0.0, 1.0))
    assert parse_axis(u.text()) == u
    assert parse_axis("q0_1=normal(1.5,0.1)").kind == "normal"  # no bound: normal is fine
    t = parse_axis("gravity=truncnormal(9.81,0.5,9,10.5)")
    assert (t.kind, t.values) == ("truncnormal", (9.81, 0.5, 9.0, 10.5))
    assert parse_axis(t.text()) == t


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("mass3=1:2:3", "unknown key 'mass3'; valid keys: mass1, mass2"),
        ("mass2=0:1:3", r"mass2 = 0 is out of range: valid is \(0, 100\] \[kg\]"),
        ("mass2=1:2:1", "n = 1 must be >= 2"),
        ("mass2=1:2:x", "n = 'x' must be a whole number"),
        ("mass2=uniform(2,1)", "needs a < b"),
        ("mass2=normal(1,0)", "sigma > 0"),
        ("mass2", "must be KEY=a:b:n"),
        ("delay=0.5,1.5", "delay = 0.5 must be a whole number"),
        ("delay=0:3:3", "delay = 1.5 must be a whole number"),
        ("mass2=1,1", "the values repeat"),
        ("friction1=-1,1", r"friction1 = -1 is out of range: valid is \[0, 1000\]"),
        # what simulate refuses, the sweep refuses at plan time: one rule per key
        ("zeta=0.5:0.9:3", r"zeta = 0.5 is out of range: valid is \[0.707107, inf\)"),
        ("zeta=uniform(0.6,0.9)", r"zeta = 0.6 is out of range"),
        ("w0=0,4", r"w0 = 0 is out of range: valid is \(0, inf\)"),
        ("mass2=normal(1,0.5)", r"normal draw can fall outside mass2's valid range \(0, 100\]"),
        ("delay=normal(3,1)", "give truncnormal"),
        ("mass2=truncnormal(1,0.5,0,2)", r"mass2 = 0 is out of range"),
        ("mass2=truncnormal(1,0.5,2,1)", "needs lo < hi"),
        ("mass2=truncnormal(1,0.5,1)", "truncnormal takes 4 numbers"),
        ("delay=truncnormal(3,1,0.5,4)", "delay = 0.5 must be a whole number"),
        ("q_noise=-0.1,0", r"q_noise = -0.1 is out of range: valid is \[0, inf\)"),
    ],
)
def test_bad_axes_say_what_is_valid(text, match):
    with pytest.raises(ConfigError, match=match):
        parse_axis(text)


def test_sample_table_is_the_grid_product_times_the_draws():
    axes = [
        parse_axis("mass2=1,1.5"),
        parse_axis("delay=0:2:3"),
        parse_axis("payload=uniform(0,1)"),
    ]
    keys, table = sample_table(axes, samples=4, seed=7)
    assert keys == ("mass2", "delay", "payload") and table.shape == (2 * 3 * 4, 3)
    # Every grid point appears with the same 4 draws (common random numbers), reproducible
    # from the seed.
    pts = {tuple(r) for r in table[:, :2]}
    assert len(pts) == 6 and all(np.sum(np.all(table[:, :2] == p, axis=1)) == 4 for p in pts)
    draws = np.random.default_rng(7).uniform(0, 1, 4)
    np.testing.assert_array_equal(table[:, 2], np.tile(draws, 6))
    _, again = sample_table(axes, samples=4, seed=7)
    _, other = sample_table(axes, samples=4, seed=8)
    np.testing.assert_array_equal(again, table)
    assert not np.array_equal(other[:, 2], table[:, 2])
    _, delays = sample_table([parse_axis("delay=uniform(0,3)")], samples=200, seed=1)
    assert set(delays[:, 0]) == {0.0, 1.0, 2.0, 3.0}


def test_each_row_is_the_single_run_of_its_sample(tmp_path):
    # The sweep's row equals a run built by hand from the same values: the plant edited through
    # MjSpec, the controller on the nominal model, the metrics of that run.
    spec = SweepSpec(
        axes=(parse_axis("mass2=1.5,0.7"), parse_axis("qdot_noise=0,0.05")),
        controllers=("mpc_n1", "one_step"),
        limits=(TorqueLimits((80.0, 80.0)),),
        samples=1,
        settings=_settings(),
    )
    outcome = run_sweep(spec, tmp_path, executor="local")
    assert outcome.complete and outcome.table.num_rows == 2 * 4
    rows = {(r["controller"], r["sample"]): r for r in outcome.table.to_pylist()}
    nominal = nominal_params()
    for name in ("mpc_n1", "one_step"):
        for sample, (m2, qdn) in enumerate([(1.5, 0.0), (1.5, 0.05), (0.7, 0.0), (0.7, 0.05)]):
            lim = TorqueLimits((80.0, 80.0))
            plant = build_plant(perturbation=PlantPerturbation.of({"mass2": m2}), limits=lim)
            ctrl = CONTROLLERS[name].build(
                nominal, MANEUVERS["paper"].q_target, lim, SHORT, timestep=0.001, control_every=1
            )
            traj = simulate(
                plant,
                ctrl,
                InitialState(MANEUVERS["paper"].q0),
                duration=SHORT.duration,
                target=MANEUVERS["paper"].q_target,
                disturbances=Disturbances(qdot_noise=qdn),
                seed=sample_seed(0, sample),
            )
            m = run_metrics(traj, limits=lim)
            row = rows[(name, sample)]
            assert (row["mass2"], row["qdot_noise"]) == (m2, qdn)
            for j, joint in enumerate(m.joints, start=1):
                assert row[f"iae_{j}"] == pytest.approx(joint.iae, rel=1e-9, abs=1e-12)
                assert row[f"offset_{j}"] == pytest.approx(joint.offset, rel=1e-9, abs=1e-12)
                assert row[f"peak_tau_{j}"] == pytest.approx(joint.peak_tau, rel=1e-12)
                assert row[f"time_at_limit_{j}"] == pytest.approx(joint.time_at_limit, abs=1e-12)


def _sweep_args(out: Path, *extra: str) -> list[str]:
    return [
        "sweep", "--out", str(out), "--vary", "mass2=uniform(0.7,1.3)", "--vary", "delay=0,1",
        "--samples", "3", "--seed", "5", "--controllers", "one_step,lq,mpc_n1",
        "--limits", "60,none", "--duration", "0.4", "--batch-samples", "2", "--worst", "0",
        "--no-plots", *extra,
    ]  # fmt: skip


def _results(out: Path):
    return pq.read_table(out / "results.parquet")


def _assert_same(a, b) -> None:
    """Same columns, types and values, bit for bit (NaN equal to NaN)."""
    assert a.schema == b.schema and a.num_rows == b.num_rows
    for name in a.column_names:
        x, y = a.column(name).to_numpy(), b.column(name).to_numpy()
        if x.dtype.kind == "f":
            np.testing.assert_array_equal(x.view(np.int64), y.view(np.int64), name)
        else:
            assert x.tolist() == y.tolist(), name


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "local"
    assert main(_sweep_args(out, "--executor", "local")) == 0
    return out


def test_a_sweep_writes_results_summary_and_manifest(reference):
    table = _results(reference)
    assert table.num_rows == 6 * 3 * 2
    info = json.loads((reference / "manifest.json").read_text())
    assert info["status"] == "complete" and info["runs"] == 36
    assert info["tasks"]["done"] == info["tasks"]["total"]
    summary = (reference / "summary.md").read_text()
    for name in ("one_step", "lq", "mpc_n1"):
        assert f"| {name} | 60 | 6 |" in summary
    assert "max |offset|" in summary


def test_processes_give_the_same_results(reference, tmp_path):
    out = tmp_path / "pool"
    assert main(_sweep_args(out, "--executor", "processes", "--workers", "2")) == 0
    _assert_same(_results(out), _results(reference))


def test_dask_on_a_local_cluster_gives_the_same_results(reference, tmp_path):
    # Slow by nature: a Dask LocalCluster of 2 worker processes is started and stopped.
    pytest.importorskip("dask.distributed", reason="needs the [dask] extra (dask[distributed])")
    out = tmp_path / "dask"
    assert main(_sweep_args(out, "--executor", "dask", "--workers", "2")) == 0
    _assert_same(_results(out), _results(reference))


def test_a_killed_sweep_resumes_to_the_same_results(reference, tmp_path):
    # Slow by nature: a real `twolink sweep` process, SIGKILLed mid-run, then resumed in a
    # second one; both pay the process start and the first process must be mid-sweep.
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "twolink_mj.cli.main", *_sweep_args(out, "--executor", "local")]
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            parts = list((out / "parts").glob("task-*.parquet")) if (out / "parts").is_dir() else []
            if len(parts) >= 3:
                break
            time.sleep(0.02)
        assert proc.poll() is None, "the sweep finished before it could be killed"
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    n_parts = len(list((out / "parts").glob("task-*.parquet")))
    total = len(plan_tasks(_spec_of(out))[2])
    assert 3 <= n_parts < total
    assert main(_sweep_args(out, "--executor", "local")) == 0
    assert json.loads((out / "manifest.json").read_text())["tasks"]["resumed"] >= 3
    _assert_same(_results(out), _results(reference))


def _spec_of(out: Path) -> SweepSpec:
    from twolink_mj.cli.main import build_parser
    from twolink_mj.cli.sweep import spec_from_args

    return spec_from_args(build_parser("sweep").parse_args(_sweep_args(out)))


def test_another_sweep_into_the_same_folder_is_refused_untouched(reference, capsys):
    before = {p: p.read_bytes() for p in reference.rglob("*") if p.is_file()}
    args = _sweep_args(reference, "--executor", "local")
    args[args.index("--seed") + 1] = "6"
    assert main(args) == 2
    assert "holds another sweep (its seed differ)" in capsys.readouterr().err
    after = {p: p.read_bytes() for p in reference.rglob("*") if p.is_file()}
    assert after == before


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--vary", "mass9=1,2"], "unknown key 'mass9'"),
        (["--vary", "payload=-1,1"], "payload = -1 is out of range"),
        (["--controllers", "pid"], "unknown"),
        (["--limits", "-5"], "tau_max"),
        (["--executor", "local", "--scheduler", "tcp://x:1"], "--scheduler needs --executor dask"),
        # argparse's own message, from the typed converters
        (["--control-every", "0"], "argument --control-every: '0' must be a whole number >= 1"),
        (["--samples", "0"], "argument --samples: '0' must be a whole number >= 1"),
        (["--workers", "1.5"], "argument --workers: '1.5' is not a whole number >= 1"),
    ],
)
def test_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, extra, match):
    out = tmp_path / "never"
    try:
        code = main([*_sweep_args(out), *extra])
    except SystemExit as exc:  # refused by argparse, before the command runs
        code = exc.code
    assert code == 2
    assert match in capsys.readouterr().err
    assert not out.exists() or not any(out.iterdir())


def test_a_config_file_gives_the_same_sweep_as_the_flags(reference, tmp_path):
    config = tmp_path / "sweep.toml"
    config.write_text(
        'vary = ["mass2=uniform(0.7,1.3)", "delay=0,1"]\n'
        'samples = 3\nseed = 5\ncontrollers = "one_step,lq,mpc_n1"\nlimits = "60,none"\n'
        "duration = 0.4\nbatch-samples = 2\nworst = 0\nno-plots = true\n"
    )
    out = tmp_path / "from_file"
    args = ["sweep", "--config", str(config), "--out", str(out), "--executor", "local"]
    assert main(args) == 0
    _assert_same(_results(out), _results(reference))
    # --vary on the command line replaces the file's list, as any flag overrides the file.
    from twolink_mj.cli.main import build_parser

    parser = build_parser("sweep")
    words = ["sweep", "--config", str(config), "--vary", "payload=0,1"]
    args = parser.parse_args(words)
    from twolink_mj.cli.main import _with_files

    args = _with_files(parser, args, words)
    assert args.vary == ["payload=0,1"]
    assert _with_files(parser, parser.parse_args(words[:3]), words[:3]).vary == [
        "mass2=uniform(0.7,1.3)",
        "delay=0,1",
    ]
    bad = tmp_path / "bad.toml"
    bad.write_text('vary = ["mass2=0:1:3"]\n')
    assert main(["sweep", "--config", str(bad), "--out", str(tmp_path / "no")]) == 2
    assert not (tmp_path / "no").exists()


def _largest_stable_delay(k1: float, k2: float, period: float) -> int:
    """Largest d with the sampled loop θ̈ = v, v_k = -k1 θ_{k-d} - k2 θ̇_{k-d} (v held) stable."""
    a = np.array([[1.0, period], [0.0, 1.0]])
    b = np.array([period**2 / 2, period])
    d = 0
    while True:
        n = 2 * (d + 2)  # x_k .. x_{k-d-1}: one spare, so d = 0 has the same layout
        m = np.zeros((n, n))
        m[0:2, 0:2] = a
        m[0:2, 2 * d : 2 * d + 2] += -np.outer(b, [k1, k2])
        m[2:, :-2] = np.eye(n - 2)
        if np.max(np.abs(np.linalg.eigvals(m))) >= 1.0:
            return d - 1
        d += 1


@pytest.mark.parametrize(("w0", "duration"), [(8.0, 16.0), (4.0, 30.0)])
def test_a_delay_sweep_finds_the_stability_limit_of_the_sampled_loop(tmp_path, w0, duration):
    # The characteristic roots give the largest stable delay d* of the linearized joint at
    # 10 ms; the sweep of the arm (no gravity, perfect model) settles one period below it and
    # does not one period above it.
    from twolink_mj.runs.config import paper_joints

    design = paper_joints(w0)[0]
    d_star = _largest_stable_delay(design.k1, design.k2, 0.01)
    assert d_star == {8.0: 8, 4.0: 17}[w0]
    out = tmp_path / "delay"
    args = [
        "sweep", "--vary", f"delay={d_star - 1},{d_star + 1}", "--vary", f"w0={w0}",
        "--control-every", "10", "--gravity", "0", "--maneuver", "small",
        "--duration", str(duration), "--controllers", "one_step", "--executor", "local",
        "--out", str(out), "--worst", "0", "--no-plots",
    ]  # fmt: skip
    assert main(args) == 0
    below, above = sorted(_results(out).to_pylist(), key=lambda r: r["delay"])
    assert below["settled"] and below["status"] == "complete"
    assert abs(below["final_error_1"]) < 1e-6
    assert not above["settled"]
    assert above["status"] == "diverged" or abs(above["final_error_1"]) > 0.1


def test_delay_plot_marks_the_largest_stable_delay_of_the_torque_hold():
    # The paper's law at 10 ms under the default torque hold: d* = 15 periods with gravity
    # (tests/sim/test_robustness_closed_form.py derives it from MuJoCo's own loop), 17 without.
    from twolink_mj.experiments.catalog.maneuvers import MANEUVERS
    from twolink_mj.experiments.sweep.plots import delay_marks, metric_figure
    from twolink_mj.experiments.sweep.task import SweepSettings

    rows = [
        {"delay": d, "limit": "none", "controller": "one_step", "status": "complete",
         "max_offset": 1e-3 * d}
        for d in (14.0, 16.0)
    ]  # fmt: skip
    marks = delay_marks(SweepSettings(maneuver=MANEUVERS["paper"], control_every=10), rows)
    assert [m[0] for m in marks] == [15.0] and "torque hold" in marks[0][1]
    flat = delay_marks(
        SweepSettings(maneuver=MANEUVERS["paper"], control_every=10, gravity=0.0), rows
    )
    assert [m[0] for m in flat] == [17.0]
    fig = metric_figure(rows, "delay", "max_offset", "max |offset| [rad]", marks=marks)
    (ax,) = fig.axes
    lines = [ln for ln in ax.get_lines() if ln.get_label().startswith("d* = 15")]
    assert len(lines) == 1 and list(lines[0].get_xdata()) == [15.0, 15.0]
    assert (
        delay_marks(SweepSettings(maneuver=MANEUVERS["paper"]), [{**rows[0], "gravity": 9.0}]) == []
    )


def test_every_key_refuses_what_the_run_refuses():
    # Each key's rule is the run's own check: the range's edge values pass it, and a value
    # just outside the range is refused by the sweep with the run's words too.
    from twolink_mj.experiments.sweep.space import SWEEP_KEYS

    for key in SWEEP_KEYS.values():
        assert key.rule is not None, key.name
        if key.low > -np.inf:
            edge = key.low + 1e-3 if key.low_open else key.low
            key.check(float(edge))
    from twolink_mj.control.design import design_from_spec

    with pytest.raises(ConfigError):  # what simulate --zeta 0.7 hits
        design_from_spec(4.0, 0.7)
    with pytest.raises(ConfigError, match="zeta = 0.7 is out of range"):
        SWEEP_KEYS["zeta"].check(0.7)


def test_truncated_normal_draws_stay_in_range_and_are_seeded():
    axis = parse_axis("mass2=truncnormal(1,0.5,0.2,1.8)")
    _, a = sample_table([axis], samples=4000, seed=7)
    _, b = sample_table([axis], samples=4000, seed=7)
    np.testing.assert_array_equal(a, b)
    x = a[:, 0]
    assert x.min() >= 0.2 and x.max() <= 1.8 and np.all(x > 1e-300)
    # The truncated normal's mean and std (scipy's closed form) within 4 standard errors.
    from scipy.stats import truncnorm

    dist = truncnorm((0.2 - 1) / 0.5, (1.8 - 1) / 0.5, loc=1.0, scale=0.5)
    assert abs(x.mean() - dist.mean()) < 4 * dist.std() / np.sqrt(x.size)
    assert x.std() == pytest.approx(dist.std(), rel=0.05)
    _, d = sample_table([parse_axis("delay=truncnormal(3,2,1,5)")], samples=500, seed=1)
    assert set(d[:, 0]) <= {1.0, 2.0, 3.0, 4.0, 5.0}


def test_cli_refuses_what_simulate_refuses_and_help_gives_the_true_ranges(tmp_path, capsys):
    out = tmp_path / "z"
    assert main(["sweep", "--vary", "zeta=0.5:0.9:3", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "zeta = 0.5 is out of range: valid is [0.707107, inf)" in err
    assert not out.exists()
    assert main(["sweep", "--vary", "mass2=normal(1,0.5)", "--out", str(out)]) == 2
    assert "truncnormal(mu,sigma,lo,hi)" in capsys.readouterr().err and not out.exists()
    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    text = capsys.readouterr().out
    assert re.search(r"zeta\s+\[0\.707107, inf\)", text)
    assert re.search(r"mass2\s+\(0, 100\]", text)
    assert "truncnormal(mu,sigma,lo,hi)" in text


def test_tau_max_with_limits_is_refused_and_rows_carry_the_applied_limit(tmp_path, capsys):
    out = tmp_path / "t"
    args = ["sweep", "--vary", "tau_max=60,80", "--controllers", "one_step", "--duration", "0.3",
            "--executor", "local", "--worst", "0", "--no-plots"]  # fmt: skip
    assert main([*args, "--limits", "50,none", "--out", str(out)]) == 2
    assert "--vary tau_max sets each sample's torque limit" in capsys.readouterr().err
    assert not out.exists()
    assert main([*args, "--out", str(out)]) == 0
    rows = _results(out).to_pylist()
    assert sorted((r["tau_max"], r["limit"]) for r in rows) == [(60.0, "60"), (80.0, "80")]
    for r in rows:  # the limit the row names is the one the torques met
        assert r["peak_tau"] <= r["tau_max"] + 1e-9


def test_the_paper_swing_under_the_torque_hold_diverges_below_the_small_signal_limit(tmp_path):
    # d* = 15 periods at 10 ms holds near θd; the full swing of π with stale M̂, Ĝ settles at
    # d = 11 and diverges at d = 12 (docs/robustness.md quotes both).
    from twolink_mj.experiments.sweep.plots import delay_marks

    out = tmp_path / "swing"
    args = [
        "sweep", "--vary", "delay=11,12", "--control-every", "10", "--maneuver", "paper",
        "--duration", "20", "--controllers", "one_step", "--executor", "local",
        "--out", str(out), "--worst", "0", "--no-plots",
    ]  # fmt: skip
    assert main(args) == 0
    below, above = sorted(_results(out).to_pylist(), key=lambda r: r["delay"])
    assert below["settled"] and below["status"] == "complete"
    assert max(abs(below["final_error_1"]), abs(below["final_error_2"])) < 1e-9
    assert above["status"] == "diverged"
    marks = delay_marks(SweepSettings(maneuver=MANEUVERS["paper"], control_every=10), [below])
    assert [m[0] for m in marks] == [15.0]

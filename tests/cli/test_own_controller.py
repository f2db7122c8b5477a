"""A user's controller named from outside the package, in simulate, compare and sweep.

The controller is written here, in a file and in a package on a temporary path (with a
dist-info that declares an entry point), and its trajectory is checked against the same
factory's controller passed to :func:`simulate` from Python, bit for bit.
"""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

from twolink_mj.cli.main import main
from twolink_mj.control.factory import RunSettings
from twolink_mj.plant.builder import build_plant, nominal_params
from twolink_mj.plant.perturbation import PlantPerturbation
from twolink_mj.plant.torque_box import TorqueLimits
from twolink_mj.runs.config import PAPER_Q0, PAPER_QD
from twolink_mj.sim.closed_loop import simulate
from twolink_mj.sim.trajectory import InitialState

# A PD law with gravity compensation and a clip, written without the package's help.
LAW = textwrap.dedent(
    """
    import math


    class PD:
        def __init__(self, model, target, limits, gain):
            self.qd = tuple(target)
            self.kp, self.kd = gain, 2.0 * math.sqrt(gain)
            self.g1 = (model.m1 + model.m2) * model.g * model.l1
            self.g2 = model.m2 * model.g * model.l2
            self.box = None if limits is None else limits.tau_max

        def reset(self, t0, q, qdot):
            pass

        def control(self, t, q1, q2, w1, w2):
            s12 = math.sin(q1 + q2)
            g = self.g1 * math.sin(q1) + self.g2 * s12
            tau1 = self.kp * (self.qd[0] - q1) - self.kd * w1 - g
            tau2 = self.kp * (self.qd[1] - q2) - self.kd * w2 - self.g2 * s12
            if self.box is not None:
                tau1 = min(max(tau1, -self.box[0]), self.box[0])
                tau2 = min(max(tau2, -self.box[1]), self.box[1])
            return (tau1, tau2)


    def make(model, target, limits, run, *, gain=60.0):
        return PD(model, target, limits, gain)


    def raises(model, target, limits, run):
        raise RuntimeError("no gains for this arm")


    def not_a_controller(model, target, limits, run):
        return 42


    class _Bad:
        def __init__(self, out):
            self.out = out

        def reset(self, t0, q, qdot):
            pass

        def control(self, t, q1, q2, w1, w2):
            return self.out


    def three(model, target, limits, run):
        return _Bad((1.0, 2.0, 3.0))


    def nan(model, target, limits, run):
        return _Bad((float("nan"), 0.0))
    """
)


@pytest.fixture
def law(tmp_path: Path) -> Path:
    path = tmp_path / "my_law.py"
    path.write_text(LAW)
    return path


@pytest.fixture
def installed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A package ``tl_user_pkg`` on sys.path with a dist-info declaring entry point ``mypd``."""
    site = tmp_path / "site"
    pkg = site / "tl_user_pkg"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text(LAW)
    info = site / "tl_user_pkg-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: tl-user-pkg\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[twolink_mj.controllers]\nmypd = tl_user_pkg:make\n")
    monkeypatch.syspath_prepend(str(site))
    return site


def _arrays(folder: Path) -> dict[str, np.ndarray]:
    with np.load(folder / "trajectory.npz") as z:
        return {k: z[k] for k in z.files}


def _python_run(factory, *, gain: float, limits: TorqueLimits | None, plant: str = ""):
    nominal = nominal_params()
    model = build_plant(perturbation=PlantPerturbation.parse(plant), limits=limits)
    run = RunSettings(period=model.opt.timestep, timestep=model.opt.timestep)
    ctrl = factory(nominal, PAPER_QD, limits, run, gain=gain)
    return simulate(model, ctrl, InitialState(PAPER_Q0), duration=0.5, target=PAPER_QD)


def _load(path: Path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("reference_law", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_file_module_and_entry_point_give_the_python_trajectory_bit_for_bit(
    tmp_path, law, installed, capsys
):
    expected = _python_run(_load(law).make, gain=60.0, limits=TorqueLimits((80.0, 80.0)))
    kinds = {f"{law}:make": "file", "tl_user_pkg:make": "module", "mypd": "entry_point"}
    for spec, kind in kinds.items():
        out = tmp_path / spec.replace("/", "_").replace(":", "_")
        args = ["simulate", "--controller", spec, "--limits", "80", "--duration", "0.5"]
        assert main([*args, "--out", str(out)]) == 0, capsys.readouterr().err
        got = _arrays(out)
        for name in ("q", "qdot", "tau", "tau_applied"):
            np.testing.assert_array_equal(got[name], getattr(expected, name), err_msg=spec)
        record = json.loads((out / "manifest.json").read_text())["parameters"]["controller"]
        assert record["kind"] == kind
        assert record["sha256"] is not None and Path(record["source"]).is_file()


def test_config_table_gives_the_label_and_keyword_parameters(tmp_path, law, capsys):
    config = tmp_path / "run.toml"
    config.write_text(f'[controllers.mine]\nspec = "{law}:make"\ngain = 30.0\n')
    out = tmp_path / "run"
    args = ["simulate", "--config", str(config), "--limits", "80,60", "--duration", "0.5"]
    assert main([*args, "--out", str(out)]) == 0, capsys.readouterr().err
    record = json.loads((out / "manifest.json").read_text())["parameters"]["controller"]
    assert record["label"] == "mine" and record["params"] == {"gain": 30.0}
    expected = _python_run(_load(law).make, gain=30.0, limits=TorqueLimits((80.0, 60.0)))
    np.testing.assert_array_equal(_arrays(out)["q"], expected.q)


def test_replay_reruns_it_bit_for_bit_and_refuses_an_edited_source(tmp_path, law, capsys):
    run, again, refused = tmp_path / "run", tmp_path / "again", tmp_path / "refused"
    args = ["simulate", "--controller", f"mine={law}:make", "--plant", "mass2=1.4"]
    assert main([*args, "--duration", "0.5", "--out", str(run)]) == 0
    assert main(["simulate", "--replay", str(run), "--out", str(again)]) == 0
    first, second = _arrays(run), _arrays(again)
    for name in first:
        np.testing.assert_array_equal(first[name], second[name], err_msg=name)
    sha = json.loads((run / "manifest.json").read_text())["parameters"]["controller"]["sha256"]
    law.write_text(LAW.replace("gain=60.0", "gain=61.0"))
    capsys.readouterr()
    assert main(["simulate", "--replay", str(run), "--out", str(refused)]) == 2
    err = capsys.readouterr().err
    assert str(law) in err and sha in err and "changed" in err
    assert not refused.exists()
    law.unlink()
    assert main(["simulate", "--replay", str(run), "--out", str(refused)]) == 2
    assert str(law) in capsys.readouterr().err and not refused.exists()


BAD = [
    ("{law_dir}/missing.py:make", "no file"),
    ("{law}:nothing", "has no attribute 'nothing'"),
    ("{law}:raises", "its factory raised RuntimeError: no gains for this arm"),
    ("{law}:not_a_controller", "returned a int, not a controller"),
    ("{law}:three", "returned 3 values"),
    ("{law}:nan", "every value must be finite"),
    ("no.such.module:make", "no module 'no'"),
    ("nonesuch", "unknown controller 'nonesuch'"),
]


@pytest.mark.parametrize("command", ["simulate", "compare", "sweep"])
@pytest.mark.parametrize(("spec", "message"), BAD)
def test_a_bad_spec_exits_2_naming_it_without_a_traceback_and_writes_nothing(
    tmp_path, law, command, spec, message, capsys
):
    text = spec.format(law=law, law_dir=law.parent)
    out = tmp_path / "out"
    flag = {"simulate": "--controller", "compare": "--controllers", "sweep": "--controllers"}
    extra = {
        "simulate": ["--duration", "0.3"],
        "compare": ["--quick", "--duration", "0.3"],
        "sweep": ["--vary", "mass2=1,2", "--duration", "0.3", "--executor", "local"],
    }[command]
    # In this process: the refusal is the command's, and a fresh process per case cost 2 s.
    try:
        code = main([command, flag[command], text, *extra, "--out", str(out)])
    except SystemExit as exc:
        code = exc.code
    stderr = capsys.readouterr().err
    assert code == 2, stderr
    assert message in stderr and "Traceback" not in stderr
    assert text.split("=")[-1].split(":")[0] in stderr or "nonesuch" in stderr
    assert not out.exists()


def test_compare_and_sweep_take_it_beside_the_built_ins(tmp_path, law, capsys, no_compare_figures):
    cmp = tmp_path / "cmp"
    args = ["compare", "--quick", "--duration", "0.5", "--no-recording", "--quiet"]
    controllers = f"one_step,mine={law}:make"
    assert (
        main([*args, "--controllers", controllers, "--plant", "mass2=1.3", "--out", str(cmp)]) == 0
    )
    table = (cmp / "table.md").read_text()
    assert "| mine |" in table and "| one_step |" in table
    info = json.loads((cmp / "manifest.json").read_text())
    assert info["controllers"] == ["one_step", "mine"] and info["plant"] == {"mass2": 1.3}
    assert info["controller_specs"][0]["source"] == str(law)
    assert "mine" in (cmp / "table.csv").read_text()
    sweep = tmp_path / "sweep"
    assert (
        main(
            [
                "sweep", "--vary", "mass2=1,1.5", "--controllers", controllers, "--duration",
                "0.5", "--executor", "processes", "--workers", "2", "--worst", "1",
                "--no-plots", "--quiet", "--out", str(sweep),
            ]
        )
        == 0
    )  # fmt: skip
    import pyarrow.parquet as pq

    rows = pq.read_table(sweep / "results.parquet").to_pylist()
    assert sorted({r["controller"] for r in rows}) == ["mine", "one_step"]
    mine = [r for r in rows if r["controller"] == "mine"]
    ref = _python_run(_load(law).make, gain=60.0, limits=None, plant="mass2=1.5")
    from twolink_mj.sim.metrics import run_metrics

    m = run_metrics(ref)
    assert [r["iae_1"] for r in mine if r["mass2"] == 1.5] == [m.joints[0].iae]


def test_simulate_limits_box_the_plant_and_reach_the_factory(tmp_path, law, capsys):
    paper, mine = tmp_path / "paper", tmp_path / "mine"
    assert main(["simulate", "--limits", "50,30", "--duration", "1", "--out", str(paper)]) == 0
    got = _arrays(paper)
    assert np.abs(got["tau"][:, 0]).max() > 50.0  # the paper's law does not clip ...
    assert (np.abs(got["tau_applied"]).max(axis=0) <= [50.0, 30.0]).all()  # ... the motors do
    assert np.isclose(np.abs(got["tau_applied"][:, 0]).max(), 50.0)
    info = json.loads((paper / "manifest.json").read_text())
    assert info["parameters"]["limits"] == {"tau_max": [50.0, 30.0]}
    args = ["simulate", "--controller", f"{law}:make", "--limits", "50,30", "--duration", "1"]
    assert main([*args, "--out", str(mine)]) == 0
    tau = _arrays(mine)["tau"]
    assert (np.abs(tau).max(axis=0) <= [50.0, 30.0]).all()  # its factory got the box
    with pytest.raises(SystemExit) as exit_:
        main(["simulate", "--limits=-3", "--out", str(tmp_path / "bad")])
    assert exit_.value.code == 2
    assert (
        "--limits: tau_max[0] = -3 must be > 0" in capsys.readouterr().err
        and not (tmp_path / "bad").exists()
    )


def test_compare_skips_the_tracking_tasks_of_a_set_point_factory(
    tmp_path, capsys, no_compare_figures
):
    example = Path(__file__).resolve().parents[2] / "examples" / "sliding_mode.py"
    out = tmp_path / "cmp"
    args = ["compare", "--controllers", f"lq,smc={example}:sliding_mode", "--maneuvers"]
    args += ["paper,track_sine", "--limits", "none", "--duration", "0.3", "--no-recording"]
    assert main([*args, "--quiet", "--out", str(out)]) == 0
    assert "skipping the tracking tasks" in capsys.readouterr().err
    rows = [line.split("|")[1:4] for line in (out / "table.md").read_text().splitlines()[2:]]
    names = [(m.strip(), c.strip()) for m, _, c in rows]
    assert names == [("paper", "lq"), ("paper", "smc"), ("track_sine", "lq")]

"""``twolink simulate`` as a user runs it: outputs, their contents, and refusals of bad input."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from twolink_mj.cli.main import main
from twolink_mj.control.design import design_from_spec
from twolink_mj.runs.config import PAPER_Q0, PAPER_QD
from twolink_mj.sim.linear_reference import sampled_data_response


def test_default_run_writes_every_output(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--out", str(out)]) == 0
    for name in ("trajectory.npz", "metrics.json", "manifest.json", "run.rrd"):
        assert (out / name).stat().st_size > 0, name
    with np.load(out / "trajectory.npz") as z:
        assert z["t"].shape == (3001,)
        for key in ("q", "qdot", "v", "tau", "q_target"):
            assert z[key].shape == (3001, 2), key
        np.testing.assert_allclose(z["q"][0], PAPER_Q0)
        np.testing.assert_allclose(z["q_target"][-1], PAPER_QD)
        # The recorded v is the paper's law on the recorded state.
        d = design_from_spec(4.0)
        np.testing.assert_allclose(
            z["v"], d.k3 * np.asarray(PAPER_QD) - d.k1 * z["q"] - d.k2 * z["qdot"], atol=1e-9
        )
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["joint1"]["band_reference"] == "step"
    assert abs(metrics["joint1"]["final_error"]) < 1e-3
    assert metrics["joint1"]["settled"] is True and abs(metrics["joint1"]["offset"]) < 1e-3
    assert metrics["diverged"] is False
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete"
    assert manifest["parameters"]["joints"][0]["w0"] == 4.0
    assert manifest["parameters"]["joints"][0]["rho"] == 0.0
    assert "mujoco" in manifest["versions"] and manifest["command"][0]
    head = next(line for line in capsys.readouterr().out.splitlines() if "settle [s]" in line)
    # The offset column follows the settling time directly.
    assert re.split(r"\s{2,}", head.strip())[:2] == ["settle [s]", "offset [rad]"]


def test_options_reach_the_run(tmp_path):
    out = tmp_path / "run"
    args = [
        "simulate",
        "--out",
        str(out),
        "--w0",
        "4,8",
        "--q0",
        "0.3,0.2",
        "--qd=1.2,-0.8",
        "--duration",
        "1.5",
        "--timestep",
        "0.002",
        "--hold",
        "synthetic",
    ]
    assert main(args) == 0
    with np.load(out / "trajectory.npz") as z:
        q_lin, _, _ = sampled_data_response(
            (design_from_spec(4.0), design_from_spec(8.0)),
            (1.2, -0.8),
            (0.3, 0.2),
            (0, 0),
            dt=0.002,
            n_steps=750,
        )
        np.testing.assert_allclose(z["q"], q_lin, atol=1e-8)


def test_pi_expressions_are_accepted(tmp_path):
    assert (
        main(["simulate", "--out", str(tmp_path / "r"), "--qd=-pi/4,pi/3", "--duration", "0.1"])
        == 0
    )
    with np.load(tmp_path / "r" / "trajectory.npz") as z:
        np.testing.assert_allclose(z["q_target"][0], (-np.pi / 4, np.pi / 3))


BAD = """<mujoco><worldbody><body><joint type="hinge" axis="0 1 0"/>
<geom size="0.1" mass="1"/></body></worldbody></mujoco>"""


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--model", "{tmp}/missing.xml"], "MJCF file not found"),
        (["--model", "{tmp}/malformed.xml"], "could not load MJCF"),
        (
            ["--model", "{tmp}/onejoint.xml"],
            "expected a chain of 2 hinge joints (njnt=nq=nv=2); found njnt=1",
        ),
        (["--w0", "0"], "w0 = 0 must be > 0"),
        (["--w0", "4,-1"], "w0 = -1 must be > 0"),
        (["--zeta", "0.6"], "zeta = 0.6 makes the horizon h complex"),
        (["--h", "0.3", "--rho=-0.1"], "rho = -0.1 must be >= 0"),
        (["--w0", "nan"], "w0 = nan is not finite"),
        (["--q0", "inf,0"], "q0[0] = inf is not finite"),
        (["--gravity", "nan"], "gravity = nan"),
        (["--timestep", "0"], "timestep = 0 must be > 0"),
        (["--timestep=-0.001"], "timestep = -0.001 must be > 0"),
        (["--duration", "0"], "duration = 0 must be > 0"),
        (["--duration=-3"], "duration = -3 must be > 0"),
        (["--w0", "4", "--h", "0.3"], "give the design one way"),
    ],
)
def test_bad_input_is_refused_before_anything_is_written(tmp_path, capsys, args, message):
    (tmp_path / "malformed.xml").write_text("<mujoco><worldbody>")
    (tmp_path / "onejoint.xml").write_text(BAD)
    out = tmp_path / "out"
    argv = ["simulate", "--out", str(out), *[a.replace("{tmp}", str(tmp_path)) for a in args]]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.startswith("twolink simulate: error:")
    assert not out.exists()


def test_unwritable_output_dir_is_refused(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("keep me")
    assert main(["simulate", "--out", str(blocker / "sub")]) == 2
    assert "cannot be written" in capsys.readouterr().err
    assert blocker.read_text() == "keep me"


def test_argparse_rejects_non_numbers(capsys):
    with pytest.raises(SystemExit) as info:
        main(["simulate", "--w0", "fast"])
    assert info.value.code == 2
    assert "'fast' is not a number" in capsys.readouterr().err


def test_diverging_run_exits_3_and_keeps_its_rows(tmp_path, capsys):
    out = tmp_path / "run"
    # A digital loop far too fast for its 1 ms period grows until a rate passes 1e4 rad/s
    # (DIVERGENCE_RATE), long before MuJoCo's own warning at 1e10.
    assert main(["simulate", "--out", str(out), "--w0", "1500", "--q0=-1.5707,1.5707"]) == 3
    assert "DIVERGENCE_RATE = ±10000 rad/s" in capsys.readouterr().err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "diverged"
    with np.load(out / "trajectory.npz") as z:
        assert 10 < z["t"].shape[0] < 3001
        assert np.all(np.isfinite(z["q"]))
        assert np.abs(z["qdot"]).max() <= 1e4  # every kept row is below the limit


def test_module_entry_point_and_help(tmp_path):
    res = subprocess.run(
        [sys.executable, "-m", "twolink_mj", "simulate", "--help"],
        capture_output=True,
        text=True,
        check=True,
        cwd=tmp_path,
    )
    for unit in ("[rad]", "[rad/s]", "[s]", "[m/s^2]"):
        assert unit in res.stdout
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_video_is_listed_in_the_manifest(tmp_path, require_system):
    require_system("egl")
    out = tmp_path / "run"
    assert main(["simulate", "--out", str(out), "--duration", "0.5", "--video"]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["files"] == ["trajectory.npz", "metrics.json", "run.rrd", "video.mp4"]
    assert (out / "video.mp4").stat().st_size > 0


def test_a_named_command_imports_only_its_own_module():
    code = (
        "import sys\n"
        "from twolink_mj.cli.main import build_parser\n"
        "p = build_parser('simulate')\n"
        "assert 'matplotlib' not in sys.modules and 'casadi' not in sys.modules, 'heavy import'\n"
        "assert p.parse_args(['simulate']).command == 'simulate'\n"
        "full = build_parser()\n"
        "choices = full._subparsers._group_actions[0].choices\n"
        "assert {'compare', 'reproduce-paper', 'render'} <= set(choices)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)

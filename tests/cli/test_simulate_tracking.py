"""``twolink simulate --reference ...``: the reference reaches the run, refusals, config files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from twolink_mj.cli.main import main
from twolink_mj.control.reference import QuinticReference, TipCircle
from twolink_mj.plant import kinematics
from twolink_mj.runs.config import PAPER_Q0, PAPER_QD


def _load(out):
    with np.load(out / "trajectory.npz") as z:
        return {k: z[k] for k in z.files}


def test_quintic_run_tracks_the_move_and_reports_it(tmp_path, capsys):
    out = tmp_path / "q"
    args = ["simulate", "--reference", "quintic", "--move-time", "1.5", "--duration", "2"]
    assert main([*args, "--out", str(out)]) == 0
    z = _load(out)
    ref = QuinticReference(PAPER_Q0, PAPER_QD, 1.5)
    np.testing.assert_array_equal(z["q_target"], ref.sample(z["t"])[0])
    np.testing.assert_allclose(z["q"][0], PAPER_Q0)  # starts on the reference
    tr = json.loads((out / "metrics.json").read_text())["tracking"]
    err = z["q_target"] - z["q"]
    np.testing.assert_allclose(tr["rms_rad"], np.sqrt(np.mean(err**2, axis=0)), rtol=1e-12)
    np.testing.assert_allclose(tr["max_rad"], np.abs(err).max(axis=0), rtol=1e-12)
    # measured: RMS 6.5e-4 / 9.6e-4 rad, the 1 ms hold error of a 1.5 s move of π
    assert max(tr["max_rad"]) < 3e-3
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["parameters"]["reference"]["kind"] == "quintic"
    assert "tracking from t = 0 s" in capsys.readouterr().out


def test_circle_run_draws_the_tip_path_and_tracks_it(tmp_path):
    out = tmp_path / "c"
    args = ["simulate", "--reference", "circle", "--center", "0.8,1", "--radius", "0.3",
            "--period", "2", "--duration", "2", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    z = _load(out)
    circle = TipCircle((0.8, 1.0), 0.3, 2.0)
    np.testing.assert_allclose(z["tip_target"], circle.tip_at(z["t"]), atol=1e-15)
    np.testing.assert_allclose(
        kinematics.tip((1.0, 1.0), z["q_target"]), z["tip_target"], atol=1e-12
    )
    tr = json.loads((out / "metrics.json").read_text())["tracking"]
    # measured: tip within 0.61 mm of the circle
    assert tr["tip_max_m"] < 1e-3


def test_a_circle_leaving_the_workspace_is_refused_and_nothing_written(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["simulate", "--reference", "circle", "--center", "1.5,1", "--radius", "0.5",
                 "--out", str(out)])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert "leaves the workspace: first at t = 0 s, tip (2, 1) m" in err, err
    assert not out.exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--reference", "waypoints"], "needs --waypoints"),
        (["--reference", "sine", "--frequency", "0"], "frequency[0] = 0 must be > 0"),
        # The library's move_time, named as the flag by the command line
        (["--reference", "quintic", "--move-time=-1"], "error: --move-time = -1 must be > 0"),
        (["--reference", "circle", "--period", "0"], "error: --period = 0 must be > 0"),
        (["--reference", "circle", "--center", "0,0.2", "--radius", "0.5"], "encloses"),
        (["--reference", "line", "--line-start", "1"], "give a point as X,Y"),
    ],
)
def test_bad_reference_values_are_refused(tmp_path, capsys, args, message):
    out = tmp_path / "out"
    assert main(["simulate", *args, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_config_file_keys_are_the_flags(tmp_path):
    flags = tmp_path / "flags"
    conf = tmp_path / "conf"
    assert main(["simulate", "--reference", "sine", "--amplitude", "0.3,0.2", "--frequency",
                 "0.5", "--duration", "1", "--out", str(flags)]) == 0  # fmt: skip
    toml = tmp_path / "run.toml"
    toml.write_text('reference = "sine"\namplitude = [0.3, 0.2]\nfrequency = 0.5\nduration = 1\n')
    assert main(["simulate", "--config", str(toml), "--out", str(conf)]) == 0
    a, b = _load(flags), _load(conf)
    for key in ("q", "q_target", "tau"):
        np.testing.assert_array_equal(a[key], b[key])
    replay = tmp_path / "replay"
    assert main(["simulate", "--replay", str(flags), "--out", str(replay)]) == 0
    np.testing.assert_array_equal(_load(replay)["q"], a["q"])


def test_help_names_the_reference_keys_with_units(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for needle in ("--reference", "--move-time", "[s]", "--amplitude", "--frequency", "[Hz]",
                   "--center", "--radius", "--period", "--elbow", "--transient"):  # fmt: skip
        assert needle in text, needle


def _min_jerk(t: np.ndarray, q0, q1, move_time: float) -> np.ndarray:
    """θd(t) of the minimum-jerk move, written out here apart from the package: (n, 2)."""
    tau = np.clip(t / move_time, 0.0, 1.0)[:, None]
    return np.asarray(q0) + (np.asarray(q1) - np.asarray(q0)) * (
        10 * tau**3 - 15 * tau**4 + 6 * tau**5
    )


def test_quintic_metrics_are_taken_against_the_moving_reference(tmp_path, capsys):
    # The move ends at 1.5 s and the run at 3 s: θd(T) = qd, and the arm is there.
    out = tmp_path / "q"
    args = ["simulate", "--reference", "quintic", "--move-time", "1.5", "--duration", "3"]
    assert main([*args, "--out", str(out)]) == 0
    z = _load(out)
    err = _min_jerk(z["t"], PAPER_Q0, PAPER_QD, 1.5) - z["q"]
    m = json.loads((out / "metrics.json").read_text())
    assert m["reference"] == "moving"
    for j in (0, 1):
        joint = m[f"joint{j + 1}"]
        assert joint["final_error"] == pytest.approx(err[-1, j], abs=1e-12)
        tail = err[-max(1, int(np.ceil(0.1 * len(err)))) :, j]
        assert joint["offset"] == pytest.approx(np.mean(tail), abs=1e-12)
        assert abs(joint["final_error"]) <= 1e-4  # not the step's π
        assert abs(joint["offset"]) <= 1e-4
        for name in ("settling_time", "settled", "overshoot", "overshoot_pct", "band_halfwidth"):
            assert joint[name] is None
    assert "defined for a step only" in m["step_only_null"]["reason"]
    np.testing.assert_allclose(
        m["tracking"]["rms_rad"], np.sqrt(np.mean(err**2, axis=0)), rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(
        m["tracking"]["max_rad"], np.abs(err).max(axis=0), rtol=0, atol=1e-12
    )
    printed = capsys.readouterr().out
    assert "n/a, the reference moves" in printed
    row = next(line for line in printed.splitlines() if line.startswith("joint 1:"))
    assert row.split()[2] == "n/a" and float(row.split()[3]) == pytest.approx(
        m["joint1"]["offset"], rel=1e-2
    )


def test_sine_offset_is_the_tail_tracking_error_not_the_distance_from_theta_d_0(tmp_path):
    out = tmp_path / "s"
    assert main(["simulate", "--reference", "sine", "--duration", "3", "--out", str(out)]) == 0
    z = _load(out)
    t = z["t"]
    ref = np.column_stack(
        [np.pi / 6 * (1 - np.cos(2 * np.pi * t)), np.pi / 4 * (1 - np.cos(2 * np.pi * t))]
    )
    err = ref - z["q"]
    m = json.loads((out / "metrics.json").read_text())
    n = len(t)
    k = int(np.ceil(0.1 * n - 1e-9))
    for j in (0, 1):
        assert m[f"joint{j + 1}"]["offset"] == pytest.approx(np.mean(err[n - k :, j]), abs=1e-12)
        assert m[f"joint{j + 1}"]["final_error"] == pytest.approx(err[-1, j], abs=1e-12)
        assert abs(m[f"joint{j + 1}"]["offset"]) < 5e-3

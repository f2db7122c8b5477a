"""``twolink simulate --plant/--delay/--qdot-noise/--quantization/--disturbance``.

What reaches the run and its manifest, --replay and --config with them, --help, and the
refusal of every bad value (exit 2, naming it, nothing written).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from twolink_mj.cli.main import build_parser, main
from twolink_mj.plant.perturbation import PLANT_KEYS, PlantPerturbation
from twolink_mj.runs.config import RunConfig, execute
from twolink_mj.sim.disturbance import Disturbances, TorqueDisturbance

FLAGS = [
    "--duration", "1.5", "--seed", "4", "--plant", "mass2=1.5,friction1=0.5", "--delay", "2",
    "--qdot-noise", "0.01", "--quantization", "1e-3", "--disturbance", "step:5,0@1",
    "--q-noise", "1e-3", "--control-every", "2",
]  # fmt: skip


def arrays(folder) -> dict[str, np.ndarray]:
    with np.load(folder / "trajectory.npz") as z:
        return {k: z[k] for k in z.files}


def test_flags_reach_the_run_and_the_manifest(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--out", str(out), *FLAGS]) == 0
    assert "leaves out frictionloss [0.5, 0.0]" in capsys.readouterr().err
    info = json.loads((out / "manifest.json").read_text())
    assert info["plant"]["perturbation"] == {"mass2": 1.5, "friction1": 0.5}
    assert info["plant"]["unmodeled"] == {"frictionloss": [0.5, 0.0]}
    assert info["disturbances"] == {
        "q_noise_rad": 1e-3,
        "qdot_noise_rad_s": 0.01,
        "quantization_rad": 1e-3,
        "delay_periods": 2,
        "torque": "step:5,0@1",
    }
    assert info["parameters"]["plant"] == {"mass2": 1.5, "friction1": 0.5}
    # The same run from Python, to the bit.
    config = RunConfig(
        duration=1.5,
        seed=4,
        control_every=2,
        q_noise_std=1e-3,
        plant=PlantPerturbation.parse("mass2=1.5,friction1=0.5"),
        disturbances=Disturbances(
            qdot_noise=0.01, quantization=1e-3, delay=2, torque=TorqueDisturbance((5.0, 0.0), 1.0)
        ),
    )
    np.testing.assert_array_equal(arrays(out)["q"], execute(config).trajectory.q)


def test_replay_and_config_file_reproduce_a_perturbed_run(tmp_path):
    first, again, from_file = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    plant = "mass2=1.2345678901234567,gain1=0.1,length2=0.9"
    flags = [*FLAGS[:4], "--plant", plant, *FLAGS[6:]]
    assert main(["simulate", "--out", str(first), *flags]) == 0
    assert main(["simulate", "--replay", str(first), "--out", str(again)]) == 0
    toml = tmp_path / "run.toml"
    toml.write_text(
        "duration = 1.5\nseed = 4\ndelay = 2\nqdot-noise = 0.01\nquantization = 1e-3\n"
        'disturbance = "step:5,0@1"\nq-noise = 1e-3\ncontrol-every = 2\n'
        "[plant]\nmass2 = 1.2345678901234567\ngain1 = 0.1\nlength2 = 0.9\n"
    )
    assert main(["simulate", "--config", str(toml), "--out", str(from_file)]) == 0
    a, b, c = arrays(first), arrays(again), arrays(from_file)
    assert a.keys() == b.keys() == c.keys()
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
        np.testing.assert_array_equal(a[name], c[name], err_msg=name)
    info = json.loads((first / "manifest.json").read_text())
    assert info["plant"]["perturbation"]["mass2"] == 1.2345678901234567  # not rounded


@pytest.mark.parametrize(
    ("flag", "value", "message"),
    [
        ("--plant", "mass2=0", "mass2 = 0.0 is out of range: valid is (0, 100] [kg]"),
        ("--plant", "mass2=1e9", "mass2 = 1000000000.0 is out of range"),
        ("--plant", "friction3=1", "unknown plant key 'friction3'; valid keys: mass1"),
        ("--plant", "gain1=-1", "gain1 = -1.0 is out of range: valid is [-0.99, 10]"),
        ("--plant", "payload", "'payload' must be KEY=VALUE"),
        ("--plant", "length1=inf", "length1 = inf is out of range"),
        ("--delay", "-1", "'-1' must be >= 0 control periods"),
        ("--delay", "1.5", "'1.5' is not a whole number of control periods"),
        ("--qdot-noise", "-0.1", "'-0.1' must be a finite number >= 0"),
        ("--quantization", "nan", "'nan' must be a finite number >= 0"),
        ("--disturbance", "step:5@1", "disturbance 'step:5@1' must be step:TAU1,TAU2@START"),
        ("--disturbance", "pulse:1,2@0.5", "disturbance 'pulse:1,2@0.5' must be"),
        ("--disturbance", "pulse:1,2@0.5+0", "duration = 0.0 must be > 0"),
        ("--disturbance", "step:1,2@-1", "disturbance start = -1 must be >= 0"),
    ],
)
def test_bad_values_are_refused_before_anything_is_written(tmp_path, capsys, flag, value, message):
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as info:
        main(["simulate", "--out", str(out), f"{flag}={value}"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and flag in err
    assert not out.exists()


def test_bad_values_in_a_config_file_name_the_file_and_write_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "keep.txt").write_text("untouched")
    toml = tmp_path / "bad.toml"
    toml.write_text("[plant]\nmass2 = -1\n")
    assert main(["simulate", "--config", str(toml), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "'plant'" in err and "mass2 = -1.0 is out of range" in err
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]


def test_help_lists_every_plant_key_and_flag_with_units():
    text = build_parser("simulate")._subparsers._group_actions[0].choices["simulate"].format_help()
    for key in PLANT_KEYS.values():
        line = next(li for li in text.splitlines() if li.strip().startswith(key.name + " "))
        assert f"[{key.unit}]" in line and key.range_text() in line, line
    for flag, unit in (
        ("--plant", "mass2=1.5"),
        ("--qdot-noise", "[rad/s]"),
        ("--quantization", "[rad]"),
        ("--delay", "control"),
        ("--disturbance", "[N m]"),
    ):
        assert flag in text and unit in text

"""``--config FILE.toml`` and ``--replay MANIFEST``: the same run as the same flags, bit for bit."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from twolink_mj.cli.main import main

FLAGS = ["--q0", "0.3,0.2", "--qd=1.2,-0.8", "--control-every", "5", "--q-noise", "1e-3",
         "--w0", "4,6", "--duration", "1.5", "--seed", "7"]  # fmt: skip
TOML = """
q0 = [0.3, 0.2]
qd = [1.2, -0.8]
control-every = 5
q_noise = 1e-3
w0 = [4, 6]
duration = 1.5
seed = 7
"""


def _arrays(folder: Path) -> dict[str, np.ndarray]:
    with np.load(folder / "trajectory.npz") as z:
        return {k: z[k] for k in z.files}


def _same(a: Path, b: Path) -> None:
    x, y = _arrays(a), _arrays(b)
    assert set(x) == set(y)
    for k in x:
        np.testing.assert_array_equal(x[k], y[k], err_msg=k)


def test_a_config_file_gives_the_same_run_as_the_flags(tmp_path, capsys):
    cfg = tmp_path / "run.toml"
    cfg.write_text(TOML)
    assert main(["simulate", "--out", str(tmp_path / "flags"), *FLAGS]) == 0
    assert main(["simulate", "--out", str(tmp_path / "file"), "--config", str(cfg)]) == 0
    _same(tmp_path / "flags", tmp_path / "file")
    flags = json.loads((tmp_path / "flags" / "manifest.json").read_text())
    file = json.loads((tmp_path / "file" / "manifest.json").read_text())
    assert flags["parameters"] == file["parameters"]


def test_flags_override_the_config_file(tmp_path, capsys):
    cfg = tmp_path / "run.toml"
    cfg.write_text(TOML)
    assert (
        main(["simulate", "--out", str(tmp_path / "a"), "--config", str(cfg), "--seed", "8"]) == 0
    )
    info = json.loads((tmp_path / "a" / "manifest.json").read_text())
    assert info["parameters"]["seed"] == 8
    assert info["parameters"]["control_every"] == 5


def test_replay_reproduces_the_trajectory_bit_for_bit(tmp_path, capsys, monkeypatch):
    assert main(["simulate", "--out", str(tmp_path / "first"), *FLAGS, "--hold", "synthetic"]) == 0
    monkeypatch.chdir(tmp_path)  # a replay from another folder finds the same MJCF
    manifest = tmp_path / "first" / "manifest.json"
    assert main(["simulate", "--replay", str(manifest), "--out", str(tmp_path / "again")]) == 0
    _same(tmp_path / "first", tmp_path / "again")
    # A flag still overrides what the manifest stored.
    assert main(["simulate", "--replay", str(manifest), "--out", "seed8", "--seed", "8"]) == 0
    assert not np.array_equal(_arrays(tmp_path / "first")["q"], _arrays(tmp_path / "seed8")["q"])


def test_the_manifest_records_the_versions_and_the_cpu(tmp_path, capsys):
    from importlib import metadata

    assert main(["simulate", "--out", str(tmp_path / "run"), "--duration", "0.1"]) == 0
    versions = json.loads((tmp_path / "run" / "manifest.json").read_text())["versions"]
    for name in ("mujoco", "numpy", "scipy", "osqp", "casadi"):
        assert versions[name] == metadata.version(name)
    assert versions["python"].count(".") == 2
    cpu = Path("/proc/cpuinfo")
    if cpu.is_file() and "model name" in cpu.read_text():
        model = next(ln for ln in cpu.read_text().splitlines() if ln.startswith("model name"))
        assert versions["cpu"] == model.split(":", 1)[1].strip()


def test_replay_warns_naming_what_differs_from_the_recorded_run(tmp_path, capsys):
    first = tmp_path / "first"
    assert main(["simulate", "--out", str(first), "--duration", "0.1"]) == 0
    capsys.readouterr()
    assert main(["simulate", "--replay", str(first), "--out", str(tmp_path / "same")]) == 0
    assert "warning" not in capsys.readouterr().err  # same software, same CPU: no warning
    info = json.loads((first / "manifest.json").read_text())
    numpy_now = info["versions"]["numpy"]
    info["versions"].update(numpy="1.0.0", cpu="Some Other CPU")
    (first / "manifest.json").write_text(json.dumps(info))
    assert main(["simulate", "--replay", str(first), "--out", str(tmp_path / "other")]) == 0
    err = capsys.readouterr().err
    assert err.count("warning:") == 1
    assert f"numpy 1.0.0 -> {numpy_now}" in err and "cpu Some Other CPU -> " in err
    assert "mujoco" not in err.split("warning:")[1].split("):")[0]  # only what differs
    _same(first, tmp_path / "other")  # the paper's law: still bit for bit


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("w00 = 4\n", "unknown key 'w00'"),
        ("duration = 'long'\n", "bad value for 'duration'"),
        ("hold = 'both'\n", "bad value for 'hold'"),
        ("q0 = [1, 2, 3]\n", "bad value for 'q0'"),
        ("video = 1\n", "bad value for 'video'"),
        ("q0 = [1, \n", "is not valid TOML"),
    ],
)
def test_a_bad_config_file_is_refused_naming_key_and_file(tmp_path, capsys, text, match):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    assert main(["simulate", "--out", str(out), "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert match in err and "bad.toml" in err
    assert not out.exists()


def test_replay_of_a_folder_without_stored_options_is_refused(tmp_path, capsys):
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "manifest.json").write_text(json.dumps({"parameters": {}}))
    assert main(["simulate", "--replay", str(tmp_path / "old"), "--out", str(tmp_path / "x")]) == 2
    assert "stored options" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_the_manifest_states_what_the_analytic_model_leaves_out(tmp_path, capsys):
    xml = (Path(__file__).resolve().parents[2] / "models" / "twolink.xml").read_text()
    damped = tmp_path / "damped.xml"
    damped.write_text(xml.replace('damping="0"', 'damping="0.25"'))
    assert main(["simulate", "--model", str(damped), "--out", str(tmp_path / "r"),
                 "--duration", "0.2"]) == 0  # fmt: skip
    info = json.loads((tmp_path / "r" / "manifest.json").read_text())
    assert info["plant"]["unmodeled"] == {"damping": [0.25, 0.25]}
    assert "damping" in capsys.readouterr().err
    plain = json.loads((tmp_path / "r" / "manifest.json").read_text())
    assert plain["plant"]["model_path"] == str(damped.resolve())


def test_compare_takes_maneuvers_limits_and_settings_from_a_config_file(
    tmp_path, capsys, no_compare_figures
):
    # One end-to-end compare (its table, not its figures) whose every setting comes from the file.
    cfg = tmp_path / "compare.toml"
    cfg.write_text(
        'controllers = "one_step,lq"\nlimits = "30,none"\nduration = 1.0\nmaneuvers_ = 0\n'
    )
    assert main(["compare", "--config", str(cfg), "--out", str(tmp_path / "bad")]) == 2
    assert "unknown key 'maneuvers_'" in capsys.readouterr().err
    cfg.write_text(
        'controllers = "one_step,lq"\nlimits = "30,none"\nduration = 1.0\n'
        "no-recording = true\n"
        "[maneuvers.reach]\nq0 = [0.1, 0.2]\nq_target = [0.5, -0.3]\n"
    )
    out = tmp_path / "c"
    assert main(["compare", "--config", str(cfg), "--maneuvers", "reach", "--out", str(out)]) == 0
    table = (out / "table.csv").read_text().splitlines()
    assert len(table) == 1 + 2 * 2
    assert all(row.startswith("reach,") for row in table[1:])

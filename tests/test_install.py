"""A non-editable install: the wheel built from this tree, installed into a fresh virtual
environment, runs ``twolink simulate`` from another folder, on the MJCF the wheel put under
``<prefix>/share/twolink_mj/models/``, and writes the same run as the checkout."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np

from twolink_mj.cli.main import main
from twolink_mj.runs.folder import load_trajectory, read_run

ROOT = Path(__file__).resolve().parents[1]
# What the build reads: pyproject.toml names README.md, the package and models/twolink.xml.
SOURCES = ("pyproject.toml", "README.md", "models", "twolink_mj")


def _run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, **kw)
    assert proc.returncode == 0, f"{cmd}: {proc.stderr[-3000:]}"
    return proc


def test_a_wheel_installed_in_a_fresh_venv_runs_simulate_from_another_folder(tmp_path):
    """Slow by nature: building the wheel, installing it into a fresh venv and running its
    ``twolink`` there (a fresh process that imports everything anew) is the test."""
    # A copy, so that the build's build/ and *.egg-info stay out of the working tree.
    src = tmp_path / "src"
    src.mkdir()
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(ROOT / name, src / name)
    pip = [sys.executable, "-m", "pip", "-q", "--disable-pip-version-check"]
    _run(
        [*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(tmp_path / "dist"), str(src)]
    )
    (wheel,) = (tmp_path / "dist").glob("twolink_mj-*.whl")
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)])
    python = venv / "bin" / "python"
    _run([*pip, "--python", str(python), "install", "--no-deps", "--no-index", str(wheel)])
    # The dependencies come from this environment, after the venv's own site-packages (a path
    # line in a .pth: this environment's own .pth files, the editable install's among them,
    # are not read, so twolink_mj can only come from the wheel).
    site = _run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"])
    Path(site.stdout.strip(), "_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["RERUN_ANALYTICS"] = "0"
    where = _run(
        [
            str(python),
            "-c",
            "import twolink_mj.plant.mjcf as m; print(m.__file__, m.DEFAULT_MODEL_PATH)",
        ],
        cwd=elsewhere,
        env=env,
    ).stdout.split()
    assert Path(where[0]).is_relative_to(venv), where
    shipped = venv / "share" / "twolink_mj" / "models" / "twolink.xml"
    assert (
        Path(where[1]) == shipped
        and shipped.read_bytes() == (ROOT / "models/twolink.xml").read_bytes()
    )
    args = ["simulate", "--out", "run", "--duration", "0.5"]
    _run([str(venv / "bin" / "twolink"), *args], cwd=elsewhere, env=env)

    run = elsewhere / "run"
    assert sorted(p.name for p in run.iterdir()) == [
        "manifest.json", "metrics.json", "run.rrd", "trajectory.npz"
    ]  # fmt: skip
    assert Path(read_run(run).model_path) == shipped
    # The same run as this checkout's.
    assert main([*args[:1], "--out", str(tmp_path / "here"), *args[3:]]) == 0
    a, b = (
        load_trajectory(run / "trajectory.npz"),
        load_trajectory(tmp_path / "here/trajectory.npz"),
    )
    assert np.array_equal(a.q, b.q) and np.array_equal(a.tau, b.tau)

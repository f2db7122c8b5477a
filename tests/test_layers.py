"""The package's layers import only downward: import-linter's contract in pyproject.toml.

plant -> control -> sim -> runs -> viz -> experiments -> cli, with ``validate`` and ``errors``
at the bottom. The check is import-linter's own; this test also proves the contract can fail.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _lint(cwd: Path, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    exe = Path(sys.executable).with_name("lint-imports")
    return subprocess.run(
        [str(exe)], cwd=cwd, capture_output=True, text=True, timeout=120, check=False, env=env
    )


def test_every_layer_imports_only_downward():
    result = _lint(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "1 kept, 0 broken" in result.stdout


def test_an_upward_import_breaks_the_contract(tmp_path):
    copy = tmp_path / "repo"
    shutil.copytree(ROOT / "twolink_mj", copy / "twolink_mj")
    shutil.copy(ROOT / "pyproject.toml", copy / "pyproject.toml")
    dynamics = copy / "twolink_mj" / "plant" / "dynamics.py"
    dynamics.write_text(dynamics.read_text() + "\nfrom twolink_mj.sim import metrics  # noqa\n")
    result = _lint(copy, env={"PYTHONPATH": str(copy), "PATH": "/usr/bin:/bin"})
    assert result.returncode != 0
    assert "twolink_mj.plant.dynamics -> twolink_mj.sim.metrics" in result.stdout

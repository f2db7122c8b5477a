"""docs/benchmark-your-controller.md, end to end: every command of the page runs, in order.

Each ``bash`` block's command runs from the repository's root with ``runs/`` replaced by a
temporary folder; the page's figures for the sliding-mode controller (our own arithmetic, the
same on every machine) are checked against what the commands wrote, the page's worst-run
command against the sweep's summary, and that run against the sweep's row, bit for bit.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "benchmark-your-controller.md"


def _blocks(kind: str) -> list[str]:
    return re.findall(rf"```{kind}\n(.*?)```", PAGE.read_text(), flags=re.S)


def _run(command: str, tmp: Path) -> str:
    words = shlex.split(command.replace("runs/", f"{tmp}/"))
    if words[0] == "twolink":
        words = [sys.executable, "-m", "twolink_mj", *words[1:]]
    elif words[0] == "python":
        words = [sys.executable, *words[1:]]
    env = {**os.environ, "RERUN_ANALYTICS": "0", "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        words, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300, check=False
    )
    assert done.returncode == 0, f"{command}\n{done.stderr}"
    return done.stdout


def _row(table_md: str, limit: str, controller: str) -> list[str]:
    for line in table_md.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if controller in cells and limit in cells[:3]:
            return cells
    raise AssertionError(f"no row {limit}/{controller}")


def test_every_command_of_the_page_runs_and_its_figures_are_the_runs(tmp_path, require_system):
    require_system("egl")  # the last command renders a video
    commands = [line for block in _blocks("bash") for line in block.splitlines() if line]
    assert [c.split()[0:2] for c in commands] == [
        ["python", "examples/sliding_mode.py"],
        ["twolink", "compare"],
        ["twolink", "sweep"],
        ["twolink", "simulate"],
    ]
    page = PAGE.read_text()
    out = _run(commands[0], tmp_path)
    assert "batch run equals the scalar run bit for bit: True" in out

    _run(commands[1], tmp_path)
    table = (tmp_path / "smc-compare" / "table.md").read_text()
    for limit in ("50", "none"):
        got = _row(table, limit, "smc")
        shown = _row(page, limit, "smc")
        # settle 1, offset 1, settle 2, offset 2, OS 1, OS 2, peak τ1 of the page's row
        assert got[4:11] == shown[2:9], (got, shown)
    info = json.loads((tmp_path / "smc-compare" / "manifest.json").read_text())
    assert info["controller_specs"][0]["source"] == str(ROOT / "examples" / "sliding_mode.py")

    _run(commands[2], tmp_path)
    summary = (tmp_path / "smc-sweep" / "summary.md").read_text()
    for controller in ("smc", "one_step"):
        assert _row(summary, "100", controller)[3] == _row(page, "100", controller)[3]
    worst = re.search(r"^    (twolink simulate .*) --out \S+$", summary, flags=re.M)
    assert worst is not None
    expected = worst.group(1).replace(f"{ROOT}/", "")
    assert commands[3].replace(" --video", "").rsplit(" --out ", 1)[0] == expected

    _run(commands[3], tmp_path)
    run = tmp_path / "smc-worst"
    assert (run / "video.mp4").stat().st_size > 0
    rows = pq.read_table(tmp_path / "smc-sweep" / "results.parquet").to_pylist()
    found = re.search(r"sample (\d+)", summary)
    assert found is not None, summary
    sample = int(found.group(1))
    row = next(r for r in rows if r["controller"] == "smc" and r["sample"] == sample)
    metrics = json.loads((run / "metrics.json").read_text())
    assert [metrics["joint1"]["iae"], metrics["joint2"]["iae"]] == [row["iae_1"], row["iae_2"]]

    (script,) = [b for b in _blocks("python") if "write_run" in b]
    (tmp_path / "snippet.py").write_text(script.replace("runs/", f"{tmp_path}/"))
    _run(f"python {tmp_path / 'snippet.py'}", tmp_path)
    manifest = json.loads((tmp_path / "smc-python" / "manifest.json").read_text())
    assert manifest["parameters"]["controller"]["params"] == {"k": 20.0}
    with np.load(tmp_path / "smc-python" / "trajectory.npz") as z:
        assert z["q"].shape == (3001, 2)

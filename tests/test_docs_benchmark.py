"""docs/benchmark-your-controller.md, end to end: every command of the page runs.

Each ``bash`` block's command runs from the repository's root with ``runs/`` replaced by a
temporary folder; the page's figures for the sliding-mode controller (our own arithmetic, the
same on every machine) are checked against what the commands wrote, the page's worst-run
command against the sweep's summary, and that run against the sweep's row, bit for bit. One
test per section, so that the workers share them (the sweep and its worst run stay together:
the second needs the first's summary).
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


def _commands() -> list[str]:
    return [line for block in _blocks("bash") for line in block.splitlines() if line]


def test_the_page_runs_the_example_then_compare_sweep_and_simulate():
    assert [c.split()[0:2] for c in _commands()] == [
        ["python", "examples/sliding_mode.py"],
        ["twolink", "compare"],
        ["twolink", "sweep"],
        ["twolink", "simulate"],
    ]


def test_the_example_runs_both_protocols_to_the_same_run(tmp_path):
    out = _run(_commands()[0], tmp_path)
    assert "batch run equals the scalar run bit for bit: True" in out


def test_the_comparison_table_has_the_pages_figures(tmp_path):
    """Slow by nature: the page's comparison, four controllers (two of them QP MPCs) at two
    limits for 3 s, with its figures and recording, in a fresh process as a reader runs it."""
    _run(_commands()[1], tmp_path)
    page = PAGE.read_text()
    table = (tmp_path / "smc-compare" / "table.md").read_text()
    for limit in ("50", "none"):
        got = _row(table, limit, "smc")
        shown = _row(page, limit, "smc")
        # settle 1, offset 1, settle 2, offset 2, OS 1, OS 2, peak τ1 of the page's row
        assert got[4:11] == shown[2:9], (got, shown)
    info = json.loads((tmp_path / "smc-compare" / "manifest.json").read_text())
    assert info["controller_specs"][0]["source"] == str(ROOT / "examples" / "sliding_mode.py")


def test_the_sweeps_success_rates_and_its_worst_run_are_the_pages(tmp_path, require_system):
    """Slow by nature: the page's 54-run sweep on a process pool, then its worst run again with
    a 90-frame video, two fresh processes (the second command needs the first's summary)."""
    require_system("egl")  # the worst run's command renders a video
    commands, page = _commands(), PAGE.read_text()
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


def test_the_python_snippet_writes_a_run_with_the_factorys_parameters(tmp_path):
    (script,) = [b for b in _blocks("python") if "write_run" in b]
    (tmp_path / "snippet.py").write_text(script.replace("runs/", f"{tmp_path}/"))
    _run(f"python {tmp_path / 'snippet.py'}", tmp_path)
    manifest = json.loads((tmp_path / "smc-python" / "manifest.json").read_text())
    assert manifest["parameters"]["controller"]["params"] == {"k": 20.0}
    with np.load(tmp_path / "smc-python" / "trajectory.npz") as z:
        assert z["q"].shape == (3001, 2)

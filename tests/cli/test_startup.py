"""What ``twolink simulate`` imports before it runs: none of the heavy libraries (issue 21).

rerun, matplotlib, CasADi, OSQP, pyarrow, scipy and Dask each take 0.1-0.9 s to import; a
default ``twolink simulate`` needs rerun only to write run.rrd, at the end, and none of the
others, so importing its module (and building its parser, what ``--help`` does) must leave all
of them out. Each check runs in a fresh interpreter, whose ``sys.modules`` says what came in.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("rerun", "matplotlib", "casadi", "osqp", "pyarrow", "scipy", "dask")


def _loaded_after(code: str) -> list[str]:
    """The HEAVY modules in sys.modules of a fresh interpreter after ``code``."""
    probe = (
        f"{code}\n"
        "import json, sys\n"
        f"print(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, timeout=120
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_importing_simulate_imports_none_of_the_heavy_libraries():
    assert _loaded_after("import twolink_mj.cli.simulate") == []


def test_simulate_help_imports_none_of_them():
    code = (
        "import contextlib, io\n"
        "from twolink_mj.cli.main import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n"
        "        main(['simulate', '--help'])\n"
        "    except SystemExit:\n"
        "        pass\n"
    )
    assert _loaded_after(code) == []


@pytest.mark.parametrize(
    ("module", "brings"),
    [
        ("twolink_mj.viz.recording", "rerun"),
        ("twolink_mj.control.mpc_qp", "osqp"),
        ("scipy.interpolate", "scipy"),
    ],
)
def test_the_probe_sees_a_heavy_import(module, brings):
    # The two checks above pass vacuously if the probe cannot see an import: it must see these.
    assert brings in _loaded_after(f"import {module}")

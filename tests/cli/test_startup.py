"""What ``twolink`` imports before it runs: ``--help`` neither numpy nor MuJoCo (issue 21).

numpy and MuJoCo take 0.15-0.6 s to import, rerun, matplotlib, CasADi, OSQP, pyarrow, scipy and
Dask 0.1-0.9 s each; a help text needs none of them, so every ``twolink SUBCOMMAND --help``
must leave all of them out. A default ``twolink simulate`` needs numpy, MuJoCo and rerun (for
run.rrd, which brings pyarrow), and none of the others, nor an OpenGL backend. Each check runs
in a fresh interpreter, whose ``sys.modules`` says what came in.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from twolink_mj.cli.commands import COMMANDS

# What a help text must not import: the numerics, the simulator, and every heavy library.
NOT_FOR_HELP = (
    "numpy",
    "mujoco",
    "rerun",
    "matplotlib",
    "casadi",
    "osqp",
    "daqp",
    "pyarrow",
    "scipy",
    "dask",
)
# What a default simulate must not import: the solvers, the plots, scipy, Dask, and an OpenGL
# backend (PyOpenGL for EGL, glfw): it renders nothing, and --video opens its own context.
NOT_FOR_SIMULATE = ("matplotlib", "casadi", "osqp", "daqp", "scipy", "dask", "OpenGL", "glfw")


def _loaded_after(code: str, names: tuple[str, ...] = NOT_FOR_HELP) -> list[str]:
    """The modules of ``names`` in sys.modules of a fresh interpreter after ``code``."""
    probe = (
        f"{code}\n"
        "import json, sys\n"
        f"print(json.dumps(sorted(m for m in {names!r} if m in sys.modules)))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, timeout=120
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _main(words: list[str]) -> str:
    """Code that runs ``twolink WORDS`` (its stdout discarded) and asserts its exit code."""
    return (
        "import contextlib, io\n"
        "from twolink_mj.cli.main import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n"
        f"        code = main({words!r})\n"
        "    except SystemExit as exc:\n"
        "        code = exc.code\n"
        "assert code == 0, code\n"
    )


def test_importing_simulate_imports_none_of_the_heavy_libraries():
    assert _loaded_after("import twolink_mj.cli.simulate") == []


@pytest.mark.parametrize("command", [c.name for c in COMMANDS])
def test_help_of_every_subcommand_imports_neither_numpy_nor_mujoco(command):
    assert _loaded_after(_main([command, "--help"])) == []


def test_a_default_simulate_imports_none_of_the_solvers_nor_scipy_nor_opengl(tmp_path: Path):
    out = tmp_path / "run"
    # rerun (for run.rrd) in the same list: it proves that the probe sees the run's imports.
    loaded = _loaded_after(_main(["simulate", "--out", str(out)]), (*NOT_FOR_SIMULATE, "rerun"))
    assert loaded == ["rerun"]
    assert (out / "run.rrd").is_file()


@pytest.mark.parametrize(
    ("module", "brings"),
    [
        ("twolink_mj.viz.recording", "rerun"),
        ("twolink_mj.control.mpc_qp", "osqp"),
        ("twolink_mj.plant.dynamics", "numpy"),
        ("twolink_mj.plant.mjcf", "mujoco"),
        ("scipy.interpolate", "scipy"),
    ],
)
def test_the_probe_sees_a_heavy_import(module, brings):
    # The checks above pass vacuously if the probe cannot see an import: it must see these.
    assert brings in _loaded_after(f"import {module}")

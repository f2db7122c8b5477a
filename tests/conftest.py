"""Shared fixtures: the paper's arm as MuJoCo loads it, its nominal parameters, and
``require_system``, which skips a test that needs a missing system package (naming the Debian
packages) or, with ``TWOLINK_REQUIRE_SYSTEM=1`` (set by ``.ci/run``), fails it. Also how
pytest-xdist shares the tests among its workers (:func:`pytest_collection_modifyitems`)."""

from __future__ import annotations

import os

# Two workers on two cores: OpenBLAS's default of one thread per core in each worker
# oversubscribes the cores, and its threads spin while they wait (a delay-limit search of
# 200 x 200 eigenproblems took three times the CPU). One BLAS thread per process, set before
# numpy loads it; the tests' subprocesses inherit it. Results do not depend on it.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import ctypes  # noqa: E402
import functools  # noqa: E402
import glob  # noqa: E402
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pytest

import twolink_mj

os.environ.setdefault("RERUN_ANALYTICS", "0")

from twolink_mj.plant.mjcf import load_model  # noqa: E402
from twolink_mj.plant.params import ArmParams

# Files whose tests are slow one by one (each runs `twolink` end to end, some in a fresh
# process) and whose module fixtures are cheap: their tests go to whichever worker is free
# (--dist loadgroup without a group). Every other file is one xdist group, so that its module
# fixtures (a comparison, Table I's runs, a sweep) are computed once, as --dist loadfile did:
# with tests/test_faults.py on one worker alone the suite waited on it for minutes. A test that
# carries its own group (tests/test_docs.py groups the examples of one command) keeps it.
SPREAD = frozenset(
    {
        "tests/test_faults.py",
        "tests/test_docs_benchmark.py",
        "tests/cli/test_own_controller.py",
        "tests/viz/test_recording.py",
        "tests/viz/test_viewer.py",
        "tests/cli/test_progress.py",
        "tests/cli/test_cli_simulate.py",
        "tests/cli/test_startup.py",
        "tests/cli/test_config_file.py",
        "tests/control/test_offset_free.py",
        "tests/sim/test_simulation.py",
    }
)

# The longest work first, so that no long test is left alone at the end while the other
# worker idles: what a group (a file) or one test of a SPREAD file takes [s], roughly, as
# `--durations=0` measured it on the 2-core EPYC under load (the ratios are what matter). A
# node id starting with the key gets its time; the rest follow in collection order, the groups
# before the single tests, which fill the gaps at the end.
SLOW = {
    "tests/viz/test_web_viewer.py": 34,  # headless Chromium drawing WebGL in software
    "tests/test_golden.py": 29,
    "tests/control/test_nmpc.py": 29,
    "tests/control/test_mpc_qp.py": 28,
    "tests/sim/test_robustness_closed_form.py": 23,
    "tests/experiments/test_compare_pictures.py": 20,
    "tests/experiments/test_compare.py": 18,
    "tests/test_docs.py::test_the_documented_figures_are_what_the_commands_print[docs/rep": 17,
    "tests/experiments/test_sweep.py": 17,
    "tests/test_docs.py::test_the_documented_figures_are_what_the_commands_print[docs/rob": 16,
    "tests/control/test_tracking.py": 15,
    "tests/test_docs_benchmark.py::test_the_sweeps": 14,
    "tests/test_faults.py::test_an_injected_enospc": 4,
    "tests/viz/test_recording.py::test_sigint": 12,
    "tests/viz/test_viewer.py::test_simulate_viewer_paces": 11,
    "tests/viz/test_video.py": 11,
    "tests/sim/test_batch.py": 10,
    "tests/experiments/test_paper_reproduce.py": 10,
    "tests/viz/test_playback.py": 10,
    "tests/test_docs_benchmark.py::test_the_comparison": 9,
    "tests/cli/test_progress.py::test_reproduce_paper": 8,
    "tests/cli/test_progress.py::test_compare": 2,  # without its figures
    "tests/test_install.py": 8,
    "tests/sim/test_simulation.py::test_torque_hold": 2,
    "tests/viz/test_recording.py::test_two_writers": 8,
    "tests/test_faults.py::test_ctrl_c": 7,
    "tests/test_docs.py::test_the_documented_figures_are_what_the_commands_print[READ": 7,
    "tests/viz/test_viewer.py::test_view_closes": 6,
}


def _slow(nodeid: str) -> float:
    return max((s for key, s in SLOW.items() if nodeid.startswith(key)), default=0.0)


def pytest_configure(config: pytest.Config) -> None:
    """Compile the package's modules once, in the controller, before the workers start.

    Many tests run ``twolink`` in a fresh interpreter. Where ``PYTHONDONTWRITEBYTECODE`` is set
    (as on the CI machines) or a module changed since its ``.pyc``, each of them compiled every
    module of the package again from source (about 0.15 s of CPU a process); pip compiles the
    dependencies when it installs them, but not an editable install's own modules.
    """
    if not hasattr(config, "workerinput"):
        import compileall

        compileall.compile_dir(str(Path(twolink_mj.__file__).parent), quiet=1)


@pytest.hookimpl(wrapper=True)
def pytest_collection(session: pytest.Session) -> object:
    """Cache the assert-rewritten test modules even where ``PYTHONDONTWRITEBYTECODE`` is set.

    pytest rewrites every test module's asserts as it collects it, in each worker, and keeps
    the result in ``__pycache__`` only where bytecode may be written: without it, the rewriting
    took about 1.7 s of CPU per process. Bytecode is written during collection alone (the
    package's own modules are compiled by :func:`pytest_configure` already); the tests run
    with the setting as it was.
    """
    del session
    was = sys.dont_write_bytecode
    sys.dont_write_bytecode = False
    try:
        return (yield)
    finally:
        sys.dont_write_bytecode = was


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """One xdist group per file, except the SPREAD files; the slowest work first (SLOW).

    The scheduler keeps this order (--no-loadscope-reorder). The order within a group is kept,
    so its module fixtures are made once, on one worker.
    """
    del config
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    for item in items:
        path = os.path.relpath(str(item.path), root).replace(os.sep, "/")
        if path not in SPREAD and item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(path))
    items.sort(
        key=lambda item: (-_slow(item.nodeid), item.get_closest_marker("xdist_group") is None)
    )


@pytest.fixture(scope="session")
def model() -> mujoco.MjModel:
    return load_model()


@pytest.fixture(scope="session")
def params(model: mujoco.MjModel) -> ArmParams:
    return ArmParams.from_model(model)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20181001)


@dataclass(frozen=True)
class SystemNeed:
    """What a group of tests needs from the system, and the Debian packages that provide it."""

    what: str
    packages: tuple[str, ...]
    probe: Callable[[], str | None]  # None when present, else what is missing


@functools.cache
def _probe_egl() -> str | None:
    # A fresh process: MuJoCo reads MUJOCO_GL once, at import, and this one may have chosen.
    code = "import mujoco; c = mujoco.GLContext(8, 8); c.make_current(); c.free()"
    env = dict(os.environ, MUJOCO_GL="egl", PYOPENGL_PLATFORM="egl")
    try:
        proc = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
        )
    except subprocess.TimeoutExpired:
        return "an EGL context took over 120 s"
    if proc.returncode == 0:
        return None
    lines = proc.stderr.strip().splitlines()
    return f"no EGL context ({lines[-1] if lines else f'exit {proc.returncode}'})"


@functools.cache
def _probe_vulkan() -> str | None:
    for lib in ("libvulkan.so.1", "libudev.so.1"):
        try:
            ctypes.CDLL(lib)
        except OSError:
            return f"{lib} is not installed"
    icds = [
        p
        for d in ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d")
        for p in glob.glob(f"{d}/lvp_icd*.json")
    ]
    return None if icds else "no lavapipe Vulkan driver (lvp_icd*.json)"


def _probe_xvfb() -> str | None:
    return None if shutil.which("Xvfb") else "Xvfb is not on PATH"


def _probe_chromium() -> str | None:
    return None if shutil.which("chromium") else "chromium is not on PATH"


SYSTEM_NEEDS: dict[str, SystemNeed] = {
    "egl": SystemNeed(
        "headless OpenGL rendering (MUJOCO_GL=egl)",
        ("libegl1", "libegl-mesa0", "libgl1", "libgles2", "libgl1-mesa-dri"),
        _probe_egl,
    ),
    "vulkan": SystemNeed(
        "the rerun viewer's headless screenshots (Vulkan)",
        ("libvulkan1", "mesa-vulkan-drivers", "libudev1"),
        _probe_vulkan,
    ),
    "xvfb": SystemNeed(
        "a virtual X display for MuJoCo's interactive viewer",
        ("xvfb", "libgl1", "libgl1-mesa-dri"),
        _probe_xvfb,
    ),
    "chromium": SystemNeed(
        "a headless browser for the web viewer that --serve hosts",
        ("chromium",),
        _probe_chromium,
    ),
}
REQUIRE_SYSTEM = "TWOLINK_REQUIRE_SYSTEM"


class RequireSystem:
    """``require_system("egl")``: skip (or, under ``TWOLINK_REQUIRE_SYSTEM=1``, fail) unless
    the system has it. ``needs`` is the table, a fixture attribute so that tests can edit it."""

    def __init__(self, needs: dict[str, SystemNeed]) -> None:
        self.needs = needs

    def __call__(self, *names: str) -> None:
        for name in names:
            need = self.needs[name]
            missing = need.probe()
            if missing is None:
                continue
            message = (
                f"needs {need.what}: {missing}; install the Debian packages "
                f"`apt-get install {' '.join(need.packages)}` (as .ci/run does)"
            )
            if os.environ.get(REQUIRE_SYSTEM, "") not in ("", "0"):
                pytest.fail(f"{message} [{REQUIRE_SYSTEM} is set: a skip is a failure]")
            pytest.skip(message)


@pytest.fixture(scope="session")
def require_system() -> RequireSystem:
    return RequireSystem(SYSTEM_NEEDS)


@pytest.fixture
def no_compare_figures(monkeypatch: pytest.MonkeyPatch) -> None:
    """``twolink compare`` (run in-process) writes its table and recording but not its figures.

    For the tests of what compare prints or tabulates: drawing its PNGs (most of a quick
    comparison's CPU, in matplotlib's layout) is checked end to end by
    tests/experiments/test_compare.py, tests/test_faults.py and tests/test_docs_benchmark.py.
    """
    from twolink_mj.experiments.compare import overlays, plots

    monkeypatch.setattr(plots, "write_figures", lambda *_: [])
    monkeypatch.setattr(overlays, "write_overlays", lambda *_: [])

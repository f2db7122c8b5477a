"""The software and the CPU a run was made with, as its manifest records them.

Results of the closed-form laws are the same to the bit on every CPU tried; those that go
through a third-party solver (OSQP, CasADi) differ in their last bits between CPUs and
versions, so ``--replay`` compares what a manifest recorded with what runs now.
"""

from __future__ import annotations

import platform
from collections.abc import Mapping
from functools import cache
from importlib import metadata
from pathlib import Path

# What a run's numbers depend on: the simulator, the arithmetic, the solvers, the recording.
PACKAGES = (
    "twolink_mj", "mujoco", "numpy", "scipy", "osqp", "casadi", "rerun-sdk", "pyarrow",
    "imageio", "imageio-ffmpeg",
)  # fmt: skip


@cache
def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux), else what ``platform`` says."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("model name", "Model", "Hardware") and value.strip():
                return value.strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages a run depends on, and the CPU model."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = _version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    out["cpu"] = cpu_model()
    return out


def _version(name: str) -> str:
    """``metadata.version(name)``, from the ``Version`` line of the metadata's headers alone.

    numpy's and scipy's METADATA carry their licence texts after the headers, and ``metadata``
    parses all of it with :mod:`email`: scanning the header block for its ``Version`` line
    takes a tenth of the time (issue 21: every ``twolink simulate`` writes a manifest). A
    version never spans lines, so the header's folding rules do not apply to it.
    """
    dist = metadata.distribution(name)
    text = dist.read_text("METADATA") or dist.read_text("PKG-INFO") or ""
    for line in text.partition("\n\n")[0].splitlines():
        key, sep, value = line.partition(":")
        if sep and key.strip().lower() == "version":
            return value.strip()
    return dist.version


def differences(recorded: Mapping[str, object]) -> list[str]:
    """``"NAME RECORDED -> NOW"`` for each recorded version (or the CPU) that differs now."""
    now = package_versions()
    return [
        f"{name} {recorded[name]} -> {now[name]}"
        for name in now
        if name in recorded and str(recorded[name]) != now[name]
    ]
